"""What a new user meets first: ``--version``, ``--help`` with the choices, the Hydra planner names and
``flowdrive simulate --quick``."""

from __future__ import annotations

from typing import Any, List

import pytest

import flowdrive_planner
from flowdrive_planner.cli import build_parser, main
from flowdrive_planner.world.simulation import suite
from flowdrive_planner.world.simulation.baselines import PLANNER_ALIASES, PLANNERS, make_planner
from flowdrive_planner.world.simulation.suite import QUICK_TYPES, TYPE_SEED_STRIDE, SuiteCase, suite_names
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES, generate_scenario


def test_version_prints_the_package_version(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"flowdrive {flowdrive_planner.__version__}\n"


def test_simulate_help_lists_planners_suites_types_and_defaults(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for name in [*PLANNERS, *PLANNER_ALIASES, *suite_names(), *SCENARIO_TYPES, *QUICK_TYPES]:
        assert name in text
    assert "(default: expert)" in text and "(default: synthetic-val)" in text
    assert "(default: None)" not in text  # options without a default say nothing about it


@pytest.mark.parametrize(("alias", "name"), sorted(PLANNER_ALIASES.items()))
def test_the_hydra_names_make_the_same_planners(alias: str, name: str) -> None:
    scenario = generate_scenario(1, "changing_lane")
    assert make_planner(alias, scenario).name() == make_planner(name, scenario).name() == name


def test_an_unknown_planner_names_the_registered_ones_and_the_aliases() -> None:
    with pytest.raises(ValueError, match=r"'flowdrive_star'.*'flow_drive_star'.*got 'flow_drive_plus'"):
        make_planner("flow_drive_plus", generate_scenario(1, "changing_lane"))


class _StopError(Exception):
    pass


def _capture_run_suite(monkeypatch: pytest.MonkeyPatch) -> List[Any]:
    seen: List[Any] = []

    def fake(cases: Any, planner: str, *args: Any, **kwargs: Any) -> Any:
        seen.extend([list(cases), planner])
        raise _StopError

    monkeypatch.setattr(suite, "run_suite", fake)
    return seen


def test_simulate_runs_a_hydra_name_under_its_registered_name(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _capture_run_suite(monkeypatch)
    with pytest.raises(_StopError):
        main(["simulate", "--planner", "flow_drive_star", "--per-type", "1", "--types", "changing_lane"])
    assert seen[1] == "flowdrive_star"


def test_quick_is_the_first_scenario_of_each_quick_type(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _capture_run_suite(monkeypatch)
    with pytest.raises(_StopError):
        main(["simulate", "--quick", "--suite", "synthetic-test"])
    all_cases, _ = suite.load_suite("synthetic-test")
    offset = all_cases[0].seed
    order = list(dict.fromkeys(case.scenario_type for case in all_cases))
    expected = [SuiteCase(offset + TYPE_SEED_STRIDE * order.index(t), t) for t in order if t in QUICK_TYPES]
    assert seen[0] == expected and len(expected) == len(QUICK_TYPES) == 5


@pytest.mark.parametrize("extra", [["--per-type", "2"], ["--types", "changing_lane"]])
def test_quick_refuses_another_selection(extra: List[str]) -> None:
    with pytest.raises(SystemExit, match="--quick is its own selection"):
        main(["simulate", "--quick", *extra])


def test_quick_prints_the_selection_and_the_whole_suite_flag(capsys: pytest.CaptureFixture) -> None:
    assert main(["simulate", "--quick", "--planner", "constant_velocity", "--no-progress"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("constant_velocity on synthetic-val (5 scenarios, non-reactive")
    assert lines[1] == "(quick selection: 5 scenarios; --suite synthetic-val for the whole suite)"
    rows = [line.split(" | ")[0].lstrip("| ") for line in lines if line.startswith("| ") and " | 1 | " in line]
    assert sorted(set(rows)) == sorted(QUICK_TYPES)
