"""The failure table of a results file: counts per type and kind, means per kind, old files refused clearly."""

from __future__ import annotations

from typing import Any, Dict, Optional

import pytest

from flowdrive_planner.world.simulation.failure_table import failure_table


def _record(scenario_type: str, score: float, failure: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    return {"scenario_type": scenario_type, "score": score, "failure": failure}


def _failure(kind: str, time_s: float, speed: float) -> Dict[str, Any]:
    return {"kind": kind, "time_s": time_s, "ego_speed_mps": speed, "other_id": None, "other_type": None}


def test_counts_per_type_and_means_per_kind() -> None:
    results = {
        "scenarios": [
            _record("changing_lane", 0.0, _failure("side", 4.0, 10.0)),
            _record("changing_lane", 0.9, _failure("comfort", 2.0, 8.0)),
            _record("changing_lane", 1.0, None),
            _record("stopping_with_lead", 0.0, _failure("rear", 6.0, 5.0)),
            _record("stopping_with_lead", 0.0, _failure("rear", 8.0, 3.0)),
        ]
    }
    lines = failure_table(results).splitlines()
    assert lines[0] == "| type | n | < 1 | rear | side | comfort |"  # only the kinds present, FAILURE_KINDS order
    assert "| changing_lane | 3 | 2 | 0 | 1 | 1 |" in lines
    assert "| stopping_with_lead | 2 | 2 | 2 | 0 | 0 |" in lines
    assert "| all | 5 | 4 | 2 | 1 | 1 |" in lines
    assert "| rear | 2 | 7.0 | 4.00 |" in lines and "| comfort | 1 | 2.0 | 8.00 |" in lines


def test_a_file_without_failures_says_so() -> None:
    table = failure_table({"scenarios": [_record("changing_lane", 1.0, None)]})
    assert "| changing_lane | 1 | 0 |" in table and "every one of the 1 scenarios scored 1" in table


def test_files_written_before_the_failure_field_are_refused_clearly() -> None:
    old = {"scenarios": [{"token": "a", "scenario_type": "x", "score": 0.5}]}
    with pytest.raises(ValueError, match="1 of 1 scenarios have no 'failure' field: the file was written before"):
        failure_table(old)
    with pytest.raises(ValueError, match="no 'scenarios' list"):
        failure_table({"meta": {}})
