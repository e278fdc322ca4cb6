"""Suites carry their map style: the held-out suite loads as tight cases on seeds of its own, the others stay
standard, an unknown style is refused, and run_case generates the case in its style."""

from __future__ import annotations

from pathlib import Path
from typing import Any, List

import pytest

from flowdrive_planner.world.simulation import suite
from flowdrive_planner.world.simulation.suite import (
    SuiteCase,
    cases_map_style,
    load_suite,
    lowest_suite_seed,
    run_case,
    suite_names,
)
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES


def test_the_held_out_suite_is_tight_on_seeds_above_the_other_suites() -> None:
    cases, reactive = load_suite("synthetic-heldout")
    assert not reactive and len(cases) == 10 * len(SCENARIO_TYPES)
    assert {case.map_style for case in cases} == {"tight"} and cases_map_style(cases) == "tight"
    assert [case.scenario_type for case in cases[::10]] == list(SCENARIO_TYPES)
    assert cases[0] == SuiteCase(2_000_000_000, SCENARIO_TYPES[0], "tight")
    others = [case for name in suite_names() if name != "synthetic-heldout" for case in load_suite(name)[0]]
    assert {case.map_style for case in others} == {"standard"}
    assert min(case.seed for case in cases) > max(case.seed for case in others)
    assert lowest_suite_seed() == 1_000_000_000  # training seeds stay where they were
    subset, _ = load_suite("synthetic-heldout", per_type=1, only_types=["changing_lane"])
    assert subset == [SuiteCase(2_000_007_000, "changing_lane", "tight")]


def test_cases_map_style_names_a_mixture() -> None:
    mixed = [SuiteCase(1, "changing_lane", "wide"), SuiteCase(2, "changing_lane")]
    assert cases_map_style(mixed) == "standard,wide" and cases_map_style([]) == "standard"


def test_a_suite_with_an_unknown_map_style_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "odd.yaml"
    path.write_text(
        "name: odd\nseed_offset: 1000000000\nscenarios_per_type: 1\nmap_style: curvy\ntypes: [changing_lane]\n"
    )
    monkeypatch.setattr(suite, "suite_path", lambda name: path)
    with pytest.raises(ValueError, match=r"load_suite\('odd'\)\.map_style: expected one of \['standard', 'wide'"):
        load_suite("odd")


class _GeneratedError(Exception):
    pass


def test_run_case_generates_the_case_in_its_map_style(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: List[Any] = []

    def fake(*args: Any) -> Any:
        seen.extend(args)
        raise _GeneratedError

    monkeypatch.setattr(suite, "generate_scenario", fake)
    with pytest.raises(_GeneratedError):
        run_case((SuiteCase(7, "changing_lane", "tight"), "constant_velocity", False, {}))
    assert seen == [7, "changing_lane", "tight"]
