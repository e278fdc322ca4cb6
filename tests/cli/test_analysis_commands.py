"""The failures / compare sub-commands on results files, through the flowdrive entry point."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List

import pytest

from flowdrive_planner.cli import SUBCOMMANDS, main


def _write(path: Path, scores: List[float], with_failures: bool = True, **meta: Any) -> Path:
    scenarios: List[Dict[str, Any]] = []
    for index, score in enumerate(scores):
        record: Dict[str, Any] = {"token": f"syn_{index}", "scenario_type": "changing_lane", "score": score}
        if with_failures:
            failure = {
                "kind": "side",
                "time_s": 3.0,
                "ego_speed_mps": 9.5,
                "other_id": "veh_1",
                "other_type": "vehicle",
            }
            record["failure"] = failure if score < 1.0 else None
        scenarios.append(record)
    path.write_text(json.dumps({"meta": {"planner": "p", "suite": "synthetic-val", **meta}, "scenarios": scenarios}))
    return path


def test_the_commands_are_registered() -> None:
    assert {"failures", "compare"} <= set(SUBCOMMANDS)


def test_failures_prints_the_table_and_refuses_old_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["failures", str(_write(tmp_path / "new.json", [1.0, 0.0]))]) == 0
    out = capsys.readouterr().out
    assert "| changing_lane | 2 | 1 | 1 |" in out and "| side | 1 | 3.0 | 9.50 |" in out
    assert main(["failures", str(_write(tmp_path / "old.json", [1.0, 0.0], with_failures=False))]) == 1
    assert "flowdrive failures: error: 2 of 2 scenarios have no 'failure' field" in capsys.readouterr().err


def test_compare_prints_the_paired_difference(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    first = _write(tmp_path / "a.json", [0.5, 1.0, 0.0], with_failures=False)
    second = _write(tmp_path / "b.json", [0.5, 1.0, 0.6])
    assert main(["compare", str(first), str(second), "--resamples", "500"]) == 0
    out = capsys.readouterr().out
    assert "B - A: +0.2000, 95 % bootstrap interval [+0.0000, +0.6000] (500 paired resamples" in out
    assert "B better in 1, worse in 0, equal in 2 scenarios" in out
    assert "| changing_lane | 3 | 0.5000 | 0.7000 | +0.2000 | 1 | 0 | 2 |" in out


def test_compare_refuses_mismatched_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    first = _write(tmp_path / "a.json", [0.5, 1.0, 0.0], reactive=False)
    assert main(["compare", str(first), str(_write(tmp_path / "b.json", [0.5], reactive=False))]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "differ in scenarios: 2 only in" in err
    assert main(["compare", str(first), str(_write(tmp_path / "b.json", [0.5], reactive=False)), "--only-common"]) == 0
    assert "over 1 scenarios" in capsys.readouterr().out
    assert main(["compare", str(first), str(_write(tmp_path / "c.json", [0.5, 1.0, 0.0], reactive=True))]) == 1
    assert "differ in agent modes: non-reactive vs reactive" in capsys.readouterr().err
