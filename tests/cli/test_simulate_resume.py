"""``flowdrive simulate --output OUT``: the journal OUT.partial.jsonl keeps every finished scenario, and
``--resume`` goes on with an interrupted run without running them again."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any, List

import pytest

from flowdrive_planner.cli import simulate
from flowdrive_planner.world.simulation import suite
from flowdrive_planner.world.simulation.journal import journal_path, read_journal

REAL_RUN_CASE = suite.run_case
SELECTION = ["--types", "stopping_with_lead,changing_lane", "--per-type", "1", "--no-progress"]


def _run(output: Path, *extra: str) -> int:
    parser = argparse.ArgumentParser(prog="flowdrive")
    simulate.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        ["simulate", "--planner", "constant_velocity", *SELECTION, "--output", str(output), *extra]
    )
    return int(args.func(args))


def _untimed(results: dict) -> list:
    """The scenarios of a results file without their planner wall-clock timings (steps kept)."""
    rows = []
    for row in results["scenarios"]:
        row = dict(row)
        rows.append((row.pop("planner_timing")["steps"], row))
    return rows


class _InterruptedError(RuntimeError):
    pass


def _interrupt_after(monkeypatch: pytest.MonkeyPatch, finished: int, calls: List[Any]) -> None:
    """Make the suite runner's ``run_case`` count its calls and raise after ``finished`` of them."""

    def counting(task: Any) -> Any:
        if len(calls) >= finished:
            raise _InterruptedError("killed")
        calls.append(task[0])
        return REAL_RUN_CASE(task)

    monkeypatch.setattr(suite, "run_case", counting)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict:
    output = tmp_path_factory.mktemp("reference") / "scores.json"
    assert _run(output) == 0
    assert not journal_path(output).exists()  # removed once the results file is written
    return json.loads(output.read_text())


def test_an_interrupted_run_resumes_without_running_its_finished_scenarios(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference: dict
) -> None:
    output = tmp_path / "scores.json"
    first: List[Any] = []
    _interrupt_after(monkeypatch, 1, first)
    with pytest.raises(_InterruptedError):
        _run(output)
    assert not output.exists()
    state = read_journal(journal_path(output))
    assert [case.scenario_type for case in state.done] == ["stopping_with_lead"]
    assert state.invocations == 1

    again: List[Any] = []
    _interrupt_after(monkeypatch, 10, again)
    assert _run(output, "--resume") == 0
    assert [case.scenario_type for case in again] == ["changing_lane"]  # the finished one did not run again
    assert not journal_path(output).exists()
    resumed = json.loads(output.read_text())
    assert _untimed(resumed) == _untimed(reference)  # every field but the wall clock
    assert resumed["types"] == reference["types"]
    assert resumed["meta"]["resumed"] == 1 and "resumed" not in reference["meta"]


def test_a_journal_is_neither_overwritten_nor_resumed_with_other_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    output = tmp_path / "scores.json"
    _interrupt_after(monkeypatch, 1, [])
    with pytest.raises(_InterruptedError):
        _run(output)
    kept = journal_path(output).read_text()
    with pytest.raises(SystemExit, match="--resume"):
        _run(output)
    with pytest.raises(SystemExit, match="planner_seed: 0 there, 3 now"):
        _run(output, "--resume", "--planner-seed", "3")
    with pytest.raises(SystemExit, match="cases: 2 scenarios there, 1 now, 1 not in both"):
        _run(output, "--resume", "--per-type", "1", "--types", "changing_lane")
    assert journal_path(output).read_text() == kept
    with pytest.raises(SystemExit, match="--resume needs --output"):
        parser = argparse.ArgumentParser(prog="flowdrive")
        simulate.register(parser.add_subparsers(dest="command"))
        args = parser.parse_args(["simulate", "--planner", "constant_velocity", *SELECTION, "--resume"])
        args.func(args)


def test_a_torn_last_line_is_dropped_and_runs_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, reference: dict
) -> None:
    output = tmp_path / "scores.json"
    _interrupt_after(monkeypatch, 2, [])
    with pytest.raises(SystemExit, match="disk full"):  # both finish; the results file cannot be written
        monkeypatch.setattr(suite, "write_results", lambda *args: (_ for _ in ()).throw(SystemExit("disk full")))
        _run(output)
    path = journal_path(output)
    lines = path.read_text().splitlines()
    assert len(lines) == 3  # identity + 2 cases
    path.write_text("\n".join([*lines[:2], lines[2][: len(lines[2]) // 2]]))  # the kill cut the last line
    with caplog.at_level(logging.WARNING):
        state = read_journal(path)
    assert len(state.done) == 1 and "torn last line" in caplog.text
    monkeypatch.undo()
    again: List[Any] = []
    _interrupt_after(monkeypatch, 10, again)
    assert _run(output, "--resume") == 0
    assert len(again) == 1
    assert _untimed(json.loads(output.read_text())) == _untimed(reference)


def test_a_resumed_journal_with_a_torn_line_stays_readable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    output = tmp_path / "scores.json"
    _interrupt_after(monkeypatch, 1, [])
    with pytest.raises(_InterruptedError):
        _run(output)
    path = journal_path(output)
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + lines[1] + "\n" + lines[1][:40])  # a second, torn copy without a newline
    monkeypatch.undo()
    monkeypatch.setattr(suite, "write_results", lambda *args: (_ for _ in ()).throw(SystemExit("disk full")))
    with pytest.raises(SystemExit, match="disk full"):  # the resumed run appends the other scenario, then fails
        _run(output, "--resume")
    state = read_journal(path)  # the torn piece was cut before the new line was appended
    assert [case.scenario_type for case in state.done] == ["stopping_with_lead", "changing_lane"]
    assert state.invocations == 2


def test_a_file_that_is_not_a_journal_is_named(tmp_path: Path) -> None:
    path = tmp_path / "x.json.partial.jsonl"
    path.write_text("hello\n")
    with pytest.raises(ValueError, match="not a run journal"):
        read_journal(path)


def test_a_run_whose_scenarios_all_finished_only_writes_the_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference: dict
) -> None:
    output = tmp_path / "scores.json"
    monkeypatch.setattr(suite, "write_results", lambda *args: (_ for _ in ()).throw(SystemExit("disk full")))
    with pytest.raises(SystemExit, match="disk full"):
        _run(output)
    monkeypatch.undo()
    calls: List[Any] = []
    _interrupt_after(monkeypatch, 0, calls)  # any scenario run now would raise
    assert _run(output, "--resume", "--workers", "2") == 0
    assert _untimed(json.loads(output.read_text())) == _untimed(reference)
