"""Joining results files: the scenarios of every part, the per-type table recomputed, mismatches refused."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List

import pytest

from flowdrive_planner.cli import main
from flowdrive_planner.world.simulation.merge import merge_results
from flowdrive_planner.world.simulation.score import METRIC_NAMES, ScenarioScore, type_table


def score(token: str, scenario_type: str, value: float) -> ScenarioScore:
    metrics = {name: value for name in METRIC_NAMES}
    return ScenarioScore(token, scenario_type, "expert", False, metrics, value)


def part(items: List[ScenarioScore], seconds: float, **meta: Any) -> Dict[str, Any]:
    base = {"planner": "expert", "suite": "synthetic-val", "reactive": False, "seconds": seconds, **meta}
    return {"meta": base, "scenarios": [{**item.__dict__} for item in items], "types": type_table(items)}


A = [score("s1", "changing_lane", 1.0), score("s2", "changing_lane", 0.5)]
B = [score("s3", "stopping_with_lead", 0.0)]


def test_merging_two_parts_keeps_every_scenario_and_recomputes_the_table() -> None:
    merged = merge_results([part(A, 10.0), part(B, 5.5)], ["a.json", "b.json"])
    assert [s["token"] for s in merged["scenarios"]] == ["s1", "s2", "s3"]
    assert merged["types"] == type_table(A + B)
    assert merged["types"]["all"]["score"] == pytest.approx(0.5)
    assert merged["meta"]["scenarios"] == 3 and merged["meta"]["seconds"] == 15.5
    assert merged["meta"]["merged_from"] == ["a.json", "b.json"] and merged["meta"]["planner"] == "expert"


def test_overlapping_or_mismatched_parts_are_refused() -> None:
    with pytest.raises(ValueError, match=r"scenario s1 is in a\.json and in b\.json"):
        merge_results([part(A, 1.0), part(A[:1], 1.0)], ["a.json", "b.json"])
    with pytest.raises(ValueError, match="differs from the parts before it in reactive"):
        merge_results([part(A, 1.0), part(B, 1.0, reactive=True)], ["a.json", "b.json"])
    with pytest.raises(ValueError, match="core_set"):
        merge_results([part(A, 1.0, core_set=[]), part(B, 1.0, core_set=["x=1"])], ["a.json", "b.json"])
    with pytest.raises(ValueError, match="checkpoint"):
        merge_results([part(A, 1.0, checkpoint=None), part(B, 1.0, checkpoint="m.pt")], ["a.json", "b.json"])
    merged = merge_results([part(A, 1.0), part(B, 1.0, planner_seed=0)], ["old.json", "new.json"])
    assert merged["meta"]["planner_seed"] == 0  # a part written before the key existed does not block the merge
    with pytest.raises(ValueError, match="no 'scenarios' list"):
        merge_results([part(A, 1.0), {"meta": {}}], ["a.json", "b.json"])
    with pytest.raises(ValueError, match=r">= 2 parts"):
        merge_results([part(A, 1.0)], ["a.json"])


def test_the_merge_command_writes_the_joined_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first, second, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "all.json"
    first.write_text(json.dumps(part(A, 1.0)))
    second.write_text(json.dumps(part(B, 2.0)))
    assert main(["merge", str(first), str(second), "--output", str(out)]) == 0
    merged = json.loads(out.read_text())
    assert len(merged["scenarios"]) == 3 and "| all | 3 | 0.5000 |" in capsys.readouterr().out
    assert main(["merge", str(first), str(first), "--output", str(out)]) == 1  # the error, not a traceback
