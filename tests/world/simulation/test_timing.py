"""Planner step times: closed-form statistics, the runner's records of injected times (a fake clock), the results
JSON round trip, and results files written before the timings still read."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import List

import numpy as np
import pytest

import flowdrive_planner.world.simulation.closed_loop as closed_loop
from flowdrive_planner.world.simulation.baselines import ConstantVelocitySimPlanner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.compare import compare_results
from flowdrive_planner.world.simulation.failure_table import failure_table
from flowdrive_planner.world.simulation.interface import SimInput, SimTrajectory
from flowdrive_planner.world.simulation.score import ScenarioScore, score_simulation
from flowdrive_planner.world.simulation.suite import results_payload, write_results
from flowdrive_planner.world.simulation.timing import PlannerTiming, planner_timing, timing_table
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

STEPS = 20
WALL_MS = [2.0 * ((7 * i) % STEPS + 1) for i in range(STEPS)]  # a permutation of 2, 4, ... 40 ms
CPU_MS = [2.0 * (i % 3) for i in range(STEPS)]  # 0, 2, 4, 0, ... ms


class _FakeClock:
    """Stands in for the ``time`` module of the runner: it moves only when the planner advances it."""

    def __init__(self) -> None:
        self.wall, self.cpu = 1000.0, 50.0

    def perf_counter(self) -> float:
        return self.wall

    def process_time(self) -> float:
        return self.cpu


class _TimedPlanner(ConstantVelocitySimPlanner):
    """Constant velocity; call ``i`` takes ``WALL_MS[i]`` wall and ``CPU_MS[i]`` CPU milliseconds on the clock."""

    def __init__(self, clock: _FakeClock) -> None:
        self.clock = clock

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        self.clock.wall += WALL_MS[planner_input.iteration] / 1e3
        self.clock.cpu += CPU_MS[planner_input.iteration] / 1e3
        return super().compute_trajectory(planner_input)


def test_statistics_of_known_step_times() -> None:
    wall_s = np.random.default_rng(0).permutation(np.arange(1, 101)) / 1e3  # 1 ... 100 ms, shuffled
    timing = planner_timing(wall_s, np.full(100, 0.002))
    assert timing.steps == 100 and timing.median_ms == pytest.approx(50.5)
    assert timing.p95_ms == pytest.approx(95.05)  # linear: 95 + 0.05 * (96 - 95)
    assert timing.mean_ms == pytest.approx(50.5) and timing.max_ms == pytest.approx(100.0)
    assert timing.cpu_s == pytest.approx(0.2)
    assert planner_timing(np.array([0.004])) == PlannerTiming(1, 4.0, 4.0, 4.0, 4.0, None)
    with pytest.raises(ValueError, match="at least one planner call"):
        planner_timing(np.zeros(0))
    with pytest.raises(ValueError, match="planner_cpu_time_s"):
        planner_timing(np.ones(3), np.ones(2))


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return generate_scenario(2, "following_lane_with_lead")


@pytest.fixture()
def timed(scenario, monkeypatch: pytest.MonkeyPatch) -> ScenarioScore:  # type: ignore[no-untyped-def]
    clock = _FakeClock()
    monkeypatch.setattr(closed_loop, "time", clock)
    result = run_scenario(scenario, _TimedPlanner(clock), SimulationConfig(steps=STEPS))
    np.testing.assert_allclose(result.planner_time_s * 1e3, WALL_MS, atol=1e-9)
    assert result.planner_cpu_time_s is not None and result.step_time_s is not None
    np.testing.assert_allclose(result.planner_cpu_time_s * 1e3, CPU_MS, atol=1e-9)
    np.testing.assert_allclose(result.step_time_s * 1e3, WALL_MS, atol=1e-9)  # the clock moves in the planner only
    return score_simulation(result, scenario)


def test_the_score_carries_the_injected_step_times(timed: ScenarioScore, scenario) -> None:  # type: ignore[no-untyped-def]
    timing = timed.planner_timing
    assert timing is not None and timing.steps == STEPS
    assert timing.median_ms == pytest.approx(21.0) and timing.p95_ms == pytest.approx(38.1)  # 38 + 0.05 * 2
    assert timing.mean_ms == pytest.approx(21.0) and timing.max_ms == pytest.approx(40.0)
    assert timing.cpu_s == pytest.approx(sum(CPU_MS) / 1e3)
    # The timing is not part of the score: the same simulation timed differently compares equal.
    untimed = score_simulation(
        run_scenario(scenario, ConstantVelocitySimPlanner(), SimulationConfig(steps=STEPS)), scenario
    )
    assert untimed == timed and replace(timed, planner_timing=None) == timed
    assert untimed.score == timed.score and untimed.metrics == timed.metrics


def test_the_results_json_keeps_the_timings_and_the_table_reads_them(timed: ScenarioScore, tmp_path: Path) -> None:
    other = replace(timed, token="syn_other", scenario_type="changing_lane")
    write_results(tmp_path / "r.json", [timed, other], {"planner": "x"})
    results = json.loads((tmp_path / "r.json").read_text())
    record = results["scenarios"][0]
    assert record["planner_timing"] == asdict(timed.planner_timing)
    assert PlannerTiming(**record["planner_timing"]) == timed.planner_timing
    cpu_per_second = sum(CPU_MS) / 1e3 / (STEPS * 0.1)
    lines = timing_table(results).splitlines()
    assert lines[0] == "| type | n | step ms median | step ms p95 | planner CPU s / simulated s |"
    assert lines[2:] == [
        f"| changing_lane | 1 | 21.0 | 38.1 | {cpu_per_second:.3f} |",
        f"| following_lane_with_lead | 1 | 21.0 | 38.1 | {cpu_per_second:.3f} |",
        f"| all | 2 | 21.0 | 38.1 | {cpu_per_second:.3f} |",
    ]


def _without_timings(payload: dict, keep: int = 0) -> dict:
    """``payload`` as a file written before the timings: the first ``keep`` records keep them."""
    scenarios: List[dict] = [dict(item) for item in payload["scenarios"]]
    for item in scenarios[keep:]:
        del item["planner_timing"]
    return {**payload, "scenarios": scenarios}


def test_files_without_timings_still_read(timed: ScenarioScore) -> None:
    scores = [timed, replace(timed, token="syn_other"), replace(timed, token="syn_third")]
    payload = json.loads(json.dumps(results_payload(scores, {"planner": "x"})))
    old = _without_timings(payload)
    assert timing_table(old) == "none of the 3 scenarios has planner timings (the file was written before they were)"
    mixed = timing_table(_without_timings(payload, keep=1)).splitlines()
    assert "| all | 1 | 21.0 | 38.1 |" in mixed[-3] and mixed[-1] == "(2 scenarios without planner timings left out)"
    assert failure_table(old) == failure_table(payload)
    assert compare_results(old, payload).mean_difference == 0.0
    without_cpu = {
        **payload,
        "scenarios": [{**s, "planner_timing": {**s["planner_timing"], "cpu_s": None}} for s in payload["scenarios"]],
    }
    assert timing_table(without_cpu).splitlines()[-1] == "| all | 3 | 21.0 | 38.1 | – |"
    with pytest.raises(ValueError, match="no 'scenarios' list"):
        timing_table({"meta": {}})
