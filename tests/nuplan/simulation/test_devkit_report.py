"""`flowdrive report` on a devkit run_simulation of the synthetic builder: the final score is the aggregator's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("nuplan")

import nuplan.planning.script as devkit_script
from hydra import compose, initialize_config_dir

from flowdrive_planner.cli import main as flowdrive_main
from flowdrive_planner.world.simulation.devkit_report import read_devkit_run
from flowdrive_planner.world.simulation.merge import merge_results
from flowdrive_planner.world.simulation.score import METRIC_NAMES

SIMULATION_DIR = str(Path(devkit_script.__file__).parent / "config" / "simulation")
SEARCHPATH = (
    "hydra.searchpath=[pkg://flowdrive_planner.config, pkg://nuplan.planning.script.config.common, "
    "pkg://nuplan.planning.script.experiments]"
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A non-reactive devkit run of two synthetic-builder scenarios with two planners: the shipped FlowDrive model
    (the FlowDrivePlannerReport columns) and the devkit's log replay (EP below 1 on these: a final score strictly
    between 0 and 1, so the weights count); no summary PDF."""
    from nuplan.planning.script.run_simulation import run_simulation

    root = tmp_path_factory.mktemp("devkit_run")
    patch = pytest.MonkeyPatch()
    for name in ("NUPLAN_EXP_ROOT", "NUPLAN_DATA_ROOT", "NUPLAN_MAPS_ROOT"):
        patch.setenv(name, str(root))
    patch.setenv("NUPLAN_SIMULATION_ALLOW_ANY_BUILDER", "1")
    output = root / "exp" / "closed_loop_nonreactive_agents" / "report_test"
    try:
        with initialize_config_dir(config_dir=SIMULATION_DIR, version_base=None):
            cfg = compose(
                "default_simulation",
                overrides=[
                    "+simulation=closed_loop_nonreactive_agents",
                    "planner=[flow_drive,log_future_planner]",
                    "planner.flow_drive.num_threads=1",
                    "scenario_builder=synthetic",
                    "scenario_filter=synthetic",
                    "scenario_filter.num_scenarios_per_type=1",
                    "scenario_filter.limit_total_scenarios=2",
                    "worker=sequential",
                    "main_callback=[time_callback,metric_file_callback,metric_aggregator_callback]",
                    f"output_dir={output}",
                    SEARCHPATH,
                ],
            )
        run_simulation(cfg)
    finally:
        patch.undo()
    return output


@pytest.mark.parametrize("planner", ["flow_drive", "LogFuturePlanner"])
def test_report_reproduces_the_aggregator_final_score(run_dir: Path, planner: str) -> None:
    import pandas

    run = read_devkit_run(run_dir, planner=planner)
    assert run.aggregator_file is not None and run.aggregator_final_score is not None
    assert run.planner == planner and run.simulations == 2 and run.failed == ()
    assert len(run.scenarios) == 2 and len({s.scenario_type for s in run.scenarios}) == 2
    assert run.final_score == pytest.approx(run.aggregator_final_score, abs=1e-12)
    assert run.types["all"]["score"] == pytest.approx(run.aggregator_final_score, abs=1e-12)
    aggregated = pandas.read_parquet(run.aggregator_file)
    aggregated = aggregated[aggregated["planner_name"] == planner].set_index("scenario")
    for item in run.scenarios:  # every scenario's score and metrics are the aggregator's row
        row = aggregated.loc[item.token]
        assert item.score == pytest.approx(float(row["score"]), abs=1e-12)
        assert item.metrics["progress"] == pytest.approx(float(row["ego_progress_along_expert_route"]))
        assert item.metrics["no_at_fault_collisions"] == pytest.approx(float(row["no_ego_at_fault_collisions"]))
        assert item.timing is not None and item.timing["compute_trajectory_runtimes_median"] > 0.0
        # FlowDrivePlannerReport columns for ours only
        assert ("planning_runtimes_median" in item.timing) == (planner == "flow_drive")
    if planner == "LogFuturePlanner":  # the log replay drives: a score strictly inside (0, 1)
        assert 0.5 < run.aggregator_final_score < 1.0


def test_a_run_of_two_planners_needs_a_choice(run_dir: Path) -> None:
    with pytest.raises(ValueError, match="planners flow_drive, LogFuturePlanner: choose one"):
        read_devkit_run(run_dir)
    with pytest.raises(ValueError, match="no planner 'idm'"):
        read_devkit_run(run_dir, planner="idm")


def test_report_cli_prints_the_tables_and_writes_a_results_file(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    output = tmp_path / "devkit.json"
    argv = ["report", str(run_dir), "--planner", "LogFuturePlanner", "--output", str(output)]
    assert flowdrive_main(argv) == 0
    printed = capsys.readouterr().out
    run = read_devkit_run(run_dir, planner="LogFuturePlanner")
    assert f"aggregator final score {run.aggregator_final_score:.4f}" in printed
    assert f"| all | 2 | {run.final_score:.4f} |" in printed and "step ms median" in printed
    results = json.loads(output.read_text())
    assert results["meta"]["reactive"] is False and results["meta"]["planner"] == "LogFuturePlanner"
    assert results["types"]["all"]["score"] == pytest.approx(run.aggregator_final_score, abs=1e-12)
    assert [set(s["metrics"]) for s in results["scenarios"]] == [set(METRIC_NAMES)] * 2
    first, second = dict(results, scenarios=results["scenarios"][:1]), dict(results, scenarios=results["scenarios"][1:])
    merged = merge_results([first, second], ["a", "b"])  # flowdrive merge reads it
    assert merged["types"]["all"]["score"] == pytest.approx(run.aggregator_final_score, abs=1e-12)
