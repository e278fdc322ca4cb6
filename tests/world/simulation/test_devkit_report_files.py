"""Reading a hand-written devkit simulation folder: scores in closed form, the aggregator's final score, the runner
report's step times, the results JSON and the refusals (no devkit needed; pandas + pyarrow or skipped)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Dict, Optional

import pytest

from flowdrive_planner.cli import main as flowdrive_main
from flowdrive_planner.world.simulation.devkit_report import (
    DEVKIT_METRIC_NAMES,
    aggregator_score,
    devkit_results_payload,
    devkit_timing_table,
    read_devkit_run,
)
from flowdrive_planner.world.simulation.merge import merge_results
from flowdrive_planner.world.simulation.score import METRIC_NAMES

needs_parquet = pytest.mark.skipif(
    importlib.util.find_spec("pandas") is None or importlib.util.find_spec("pyarrow") is None,
    reason="pandas and pyarrow (the nuplan extra) are not installed",
)

ONES = dict.fromkeys(DEVKIT_METRIC_NAMES, 1.0)
# token -> (type, devkit metric scores); the CLS of each in closed form
SCENARIOS: Dict[str, tuple] = {
    "aaaa000000000001": ("type_a", {**ONES, "ego_progress_along_expert_route": 0.5}),  # (2.5 + 5 + 4 + 2) / 16
    "aaaa000000000002": ("type_a", {**ONES, "no_ego_at_fault_collisions": 0.5}),  # 0.5 * 16 / 16
    "bbbb000000000003": ("type_b", {**ONES, "ego_is_comfortable": 0.0}),  # (5 + 5 + 4) / 16
}
EXPECTED = {"aaaa000000000001": 13.5 / 16, "aaaa000000000002": 0.5, "bbbb000000000003": 14.0 / 16}
FINAL = (13.5 / 16 + 0.5 + 14.0 / 16) / 3


def _write_run(root: Path, planner: str = "flow_drive", aggregator: Optional[float] = FINAL) -> Path:
    """A devkit-like folder ``root/closed_loop_reactive_agents/run``: the eight CLS metric files plus a
    statistics-only ``ego_jerk``, an aggregator table and a runner report with one failed simulation."""
    import pandas

    run = root / "closed_loop_reactive_agents" / "run"
    (run / "metrics").mkdir(parents=True)
    for metric in [*DEVKIT_METRIC_NAMES, "ego_jerk"]:
        rows = [
            {
                "log_name": f"synthetic_{i}",
                "scenario_name": token,
                "scenario_type": kind,
                "planner_name": planner,
                "metric_computator": metric,
                "metric_statistics_name": metric,
                "metric_score": scores.get(metric),  # None for ego_jerk
                "metric_category": "Violations",
            }
            for i, (token, (kind, scores)) in enumerate(SCENARIOS.items())
        ]
        pandas.DataFrame(rows).to_parquet(run / "metrics" / f"{metric}.parquet")
    if aggregator is not None:
        (run / "aggregator_metric").mkdir()
        table = [{"scenario": t, "planner_name": planner, "score": EXPECTED[t]} for t in SCENARIOS]
        table.append({"scenario": "final_score", "planner_name": planner, "score": aggregator})
        pandas.DataFrame(table).to_parquet(run / "aggregator_metric" / "x_weighted_average_metrics_2026.parquet")
    report = [
        {
            "succeeded": token != "bbbb000000000003",
            "error_message": None if token != "bbbb000000000003" else "Traceback ...\nRuntimeError: boom",
            "scenario_name": token,
            "planner_name": planner,
            "log_name": "x",
            "compute_trajectory_runtimes_mean": 0.02 * (i + 1),
            "compute_trajectory_runtimes_median": 0.01 * (i + 1),
            "compute_trajectory_runtimes_std": 0.001,
            "planning_runtimes_median": 0.008 * (i + 1),
            "fallback_flags_mean": 0.1 * i,
            "duration": 12.0,
        }
        for i, token in enumerate(SCENARIOS)
    ]
    pandas.DataFrame(report).to_parquet(run / "runner_report.parquet")
    return run


def test_aggregator_score_is_the_devkit_weighted_average() -> None:
    assert aggregator_score(ONES) == 1.0
    assert aggregator_score({**ONES, "ego_progress_along_expert_route": 0.5}) == pytest.approx(13.5 / 16)
    assert aggregator_score({**ONES, "drivable_area_compliance": 0.0}) == 0.0
    # any other scored metric weighs 1, a None one is left out
    assert aggregator_score({**ONES, "extra_metric": 0.0, "ego_jerk": None}) == pytest.approx(16 / 17)
    assert aggregator_score({"no_ego_at_fault_collisions": 1.0}) == 0.0  # no weighted metric


@needs_parquet
def test_a_hand_written_run_gives_the_closed_form_table(tmp_path: Path) -> None:
    run = read_devkit_run(_write_run(tmp_path))
    assert run.planner == "flow_drive" and run.simulations == 3
    assert {s.token: s.score for s in run.scenarios} == pytest.approx(EXPECTED)
    assert run.final_score == pytest.approx(FINAL) and run.aggregator_final_score == pytest.approx(FINAL)
    assert run.types["type_a"]["count"] == 2 and run.types["type_a"]["score"] == pytest.approx((13.5 / 16 + 0.5) / 2)
    assert run.types["type_a"]["progress"] == pytest.approx(0.75)
    assert run.types["all"]["comfort"] == pytest.approx(2 / 3)
    assert run.scenarios[0].devkit_metrics["ego_jerk"] is None
    assert run.failed == (("bbbb000000000003", "RuntimeError: boom"),)
    timing = run.scenarios[1].timing
    assert timing is not None and timing["compute_trajectory_runtimes_median"] == pytest.approx(20.0)  # ms
    assert timing["fallback_flags_mean"] == pytest.approx(0.1) and "duration" not in timing
    table = devkit_timing_table(run)
    assert "| type_a | 2 | 15.0 | 30.0 | – | 12.0 | 0.050 |" in table  # medians of (10, 20), (20, 40), (8, 16)
    assert "| all | 3 | 20.0 | 40.0 | – | 16.0 | 0.100 |" in table


@needs_parquet
def test_the_results_json_is_read_by_merge(tmp_path: Path) -> None:
    payload = devkit_results_payload(read_devkit_run(_write_run(tmp_path)))
    meta = payload["meta"]
    assert (
        isinstance(meta, dict) and meta["reactive"] is True and meta["aggregator_final_score"] == pytest.approx(FINAL)
    )
    scenarios = payload["scenarios"]
    assert isinstance(scenarios, list) and [set(s["metrics"]) for s in scenarios] == [set(METRIC_NAMES)] * 3
    parsed = json.loads(json.dumps(payload))
    merged = merge_results([dict(parsed, scenarios=scenarios[:1]), dict(parsed, scenarios=scenarios[1:])], ["a", "b"])
    assert set(merged["types"]) == {"type_a", "type_b", "all"}
    for name, row in parsed["types"].items():
        assert merged["types"][name] == pytest.approx(row)


@needs_parquet
def test_the_cli_prints_both_final_scores_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = _write_run(tmp_path, aggregator=0.25)  # an aggregator of other weights: printed as it is
    output = tmp_path / "r.json"
    assert flowdrive_main(["report", str(run_dir), "--per-scenario", "--output", str(output)]) == 0
    printed = capsys.readouterr().out
    assert f"final score {FINAL:.4f} (recomputed from metrics/); aggregator final score 0.2500" in printed
    assert "| bbbb000000000003 | type_b | 0.8750 |" in printed and "failed simulation bbbb000000000003" in printed
    assert json.loads(output.read_text())["types"]["all"]["score"] == pytest.approx(FINAL)


@needs_parquet
def test_bad_folders_are_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="no metrics/ folder"):
        read_devkit_run(tmp_path)
    run_dir = _write_run(tmp_path, aggregator=None)
    assert read_devkit_run(run_dir).aggregator_final_score is None
    with pytest.raises(ValueError, match="no planner 'idm'"):
        read_devkit_run(run_dir, planner="idm")
    (run_dir / "metrics" / "ego_is_comfortable.parquet").unlink()
    with pytest.raises(ValueError, match="has no score for ego_is_comfortable"):
        read_devkit_run(run_dir)
    import pandas

    pandas.DataFrame({"scenario_name": ["x"]}).to_parquet(run_dir / "metrics" / "odd.parquet")
    with pytest.raises(ValueError, match=r"odd\.parquet: not a devkit metric file \(no column scenario_type"):
        read_devkit_run(run_dir)
    assert flowdrive_main(["report", str(tmp_path / "nowhere")]) == 1
    assert "no folder" in capsys.readouterr().err


def test_without_pandas_the_error_names_the_nuplan_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match=r"flowdrive-planner\[nuplan\]"):
        read_devkit_run(tmp_path)
    assert flowdrive_main(["report", str(tmp_path)]) == 1
    assert "flowdrive report: error: reading devkit results needs pandas and pyarrow" in capsys.readouterr().err
