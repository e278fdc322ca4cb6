"""FlowDrivePlanner: light and picklable construction, lazy loading, devkit trajectories, never an exception."""

from __future__ import annotations

import dataclasses
import logging
import pickle
import re
from pathlib import Path
from typing import Any, Dict, List, Optional

import pytest

pytest.importorskip("nuplan")

import numpy as np
import torch
from nuplan.planning.simulation.trajectory.interpolated_trajectory import InterpolatedTrajectory

import flowdrive_planner.nuplan.simulation.planner as planner_module
from flowdrive_planner.model import FlowDriveNet, ModelConfig, save_checkpoint
from flowdrive_planner.nuplan.simulation.planner import STAGE_REPORT_FIELDS, FlowDrivePlanner, FlowDrivePlannerReport
from flowdrive_planner.planning import CORE_STAGES, Plan
from tests.nuplan.devkit_world import RoadScenario, simulation_input


def _small_config() -> ModelConfig:
    return ModelConfig(
        hidden_dim=32,
        num_heads=2,
        encoder_depth=1,
        decoder_depth=1,
        mixer_token_dim=16,
        mixer_channel_dim=32,
        time_frequency_dim=64,
        dropout=0.0,
        drop_path=0.0,
    )


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = FlowDriveNet(_small_config())
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "small.pt", net)


def test_construction_loads_nothing_and_the_planner_pickles(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the constructor must not load a network")

    monkeypatch.setattr(planner_module, "load_planner_network", refuse)
    planner = FlowDrivePlanner(checkpoint_path="/does/not/exist.pt", mode="flowdrive", num_threads=1)
    assert planner.core is None and planner.requires_scenario is False
    assert planner.name() == "flow_drive"
    clone = pickle.loads(pickle.dumps(planner))
    assert clone.name() == "flow_drive" and clone.mode == "flowdrive" and clone.core is None
    assert FlowDrivePlanner(checkpoint_path=None).name() == "flow_drive_star"


def test_a_missing_checkpoint_fails_in_initialize_naming_the_path() -> None:
    scenario = RoadScenario()
    _, initialization = simulation_input(scenario)
    planner = FlowDrivePlanner(checkpoint_path="/nowhere/flowdrive_missing.pt")
    with pytest.raises(FileNotFoundError, match=re.escape("/nowhere/flowdrive_missing.pt")):
        planner.initialize(initialization)
    with pytest.raises(ValueError, match="checkpoint_path is null but checkpoint_format is 'official'"):
        FlowDrivePlanner(checkpoint_path=None, checkpoint_format="official").initialize(initialization)


def test_no_checkpoint_path_plans_with_the_embedded_model() -> None:
    from flowdrive_planner.model.checkpoint import load_checkpoint
    from flowdrive_planner.weights import embedded_checkpoint

    scenario = RoadScenario()
    _, initialization = simulation_input(scenario)
    planner = FlowDrivePlanner(checkpoint_path=None, mode="flowdrive", num_threads=1)
    planner.initialize(initialization)
    shipped = load_checkpoint(embedded_checkpoint())
    loaded = dict(planner.core.net.named_parameters())  # type: ignore[union-attr]
    assert all(torch.equal(loaded[name], value) for name, value in shipped.named_parameters())


def test_bad_settings_fail_at_construction_with_the_field_name() -> None:
    with pytest.raises(ValueError, match="mode"):
        FlowDrivePlanner(mode="flowdrive_plus")
    with pytest.raises(ValueError, match="output_horizon_s"):
        FlowDrivePlanner(output_horizon_s=2.0)
    with pytest.raises(ValueError, match="checkpoint_format"):
        FlowDrivePlanner(checkpoint_format="onnx")
    with pytest.raises(ValueError, match="unknown keys"):
        FlowDrivePlanner(core={"num_candidates": 3})


@pytest.mark.parametrize(("mode", "horizon_s", "states"), [("flowdrive_star", 8.0, 81), ("flowdrive", 4.0, 41)])
def test_a_step_on_a_devkit_scenario_returns_a_trajectory_from_the_current_state(
    checkpoint: Path, mode: str, horizon_s: float, states: int
) -> None:
    scenario = RoadScenario()
    current_input, initialization = simulation_input(scenario)
    planner = FlowDrivePlanner(checkpoint_path=str(checkpoint), mode=mode, output_horizon_s=horizon_s, num_threads=1)
    planner.initialize(initialization)
    trajectory = planner.compute_trajectory(current_input)
    assert isinstance(trajectory, InterpolatedTrajectory)
    sampled = trajectory.get_sampled_trajectory()
    assert len(sampled) == states
    current = current_input.history.current_state[0]
    assert sampled[0] is current
    times = np.array([state.time_us - current.time_us for state in sampled])
    np.testing.assert_array_equal(times, np.arange(states) * 100_000)
    poses = np.array([[s.rear_axle.x, s.rear_axle.y] for s in sampled])
    assert np.all(np.isfinite(poses))
    report = planner.generate_planner_report()
    assert isinstance(report, FlowDrivePlannerReport)
    assert report.fallback_flags == [0.0]
    assert len(report.compute_trajectory_runtimes) == len(report.planning_runtimes) == 1
    assert report.planning_runtimes[0] > 0
    assert "planning_runtimes_mean" in report.compute_summary_statistics()
    assert planner.generate_planner_report().planning_runtimes == []  # cleared


def test_the_report_holds_the_core_stage_times_of_every_step(checkpoint: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Stage times injected into real plans come back per step in seconds, 0.0 where a stage did not run."""
    current_input, initialization = simulation_input(RoadScenario())
    planner = FlowDrivePlanner(checkpoint_path=str(checkpoint), mode="flowdrive", num_threads=1)
    planner.initialize(initialization)
    assert planner.core is not None
    injected: List[Dict[str, float]] = [{"encode": 40.0, "sample": 250.0, "total": 300.0}, {"score.track": 7.5}]
    real_plan = planner.core.plan

    def timed_plan(scene: Any, generator: Optional[torch.Generator] = None) -> Plan:
        step = len(steps)
        steps.append(step)
        return dataclasses.replace(real_plan(scene, generator), timings_ms=dict(injected[step]))

    steps: List[int] = []
    monkeypatch.setattr(planner.core, "plan", timed_plan)
    planner.compute_trajectory(current_input)
    planner.compute_trajectory(current_input)
    report = planner.generate_planner_report(clear_stats=False)
    report_fields = {item.name for item in dataclasses.fields(FlowDrivePlannerReport)}
    assert set(STAGE_REPORT_FIELDS) == set(CORE_STAGES) and set(STAGE_REPORT_FIELDS.values()) <= report_fields
    assert report.encode_runtimes == [0.04, 0.0] and report.sample_runtimes == [0.25, 0.0]
    assert report.score_track_runtimes == [0.0, 0.0075] and report.select_runtimes == [0.0, 0.0]
    for stage in CORE_STAGES:
        expected = [step.get(stage, 0.0) / 1e3 for step in injected]
        assert getattr(report, STAGE_REPORT_FIELDS[stage]) == expected
    summary = report.compute_summary_statistics()
    assert summary["encode_runtimes_median"] == pytest.approx(0.02)
    assert summary["score_track_runtimes_mean"] == pytest.approx(0.00375)
    assert pickle.loads(pickle.dumps(planner)).generate_planner_report().encode_runtimes == []
    assert planner.generate_planner_report().encode_runtimes == [0.04, 0.0]
    assert planner.generate_planner_report().encode_runtimes == []  # cleared
    failing = FlowDrivePlanner(checkpoint_path=str(checkpoint))  # not initialized: every step falls back
    failing.compute_trajectory(current_input)
    failed = failing.generate_planner_report()
    assert failed.fallback_flags == [1.0]
    assert all(getattr(failed, name) == [0.0] for name in STAGE_REPORT_FIELDS.values())


def test_the_network_is_cached_per_process(checkpoint: Path) -> None:
    _, initialization = simulation_input(RoadScenario())
    first, second = FlowDrivePlanner(checkpoint_path=str(checkpoint)), FlowDrivePlanner(checkpoint_path=str(checkpoint))
    first.initialize(initialization)
    second.initialize(initialization)
    assert first.core is not None and second.core is not None
    assert first.core.net is second.core.net and first.core is not second.core


def test_a_failing_step_returns_a_brake_plan_and_warns(checkpoint: Path, caplog: pytest.LogCaptureFixture) -> None:
    scenario = RoadScenario()
    current_input, _ = simulation_input(scenario)
    uninitialized = FlowDrivePlanner(checkpoint_path=str(checkpoint))
    with caplog.at_level(logging.WARNING, logger="flowdrive_planner.nuplan.simulation.planner"):
        trajectory = uninitialized.compute_trajectory(current_input)
    assert "initialize() was not called" in caplog.text
    sampled = trajectory.get_sampled_trajectory()
    assert len(sampled) == 81
    xs = np.array([s.rear_axle.x for s in sampled])
    speed = current_input.history.current_state[0].dynamic_car_state.rear_axle_velocity_2d.x
    # brake at 3 m/s^2 from the current speed: the stopping distance v^2 / 6, straight ahead
    assert xs[-1] - xs[0] == pytest.approx(speed**2 / 6.0, rel=1e-6)
    assert uninitialized.generate_planner_report().fallback_flags == [1.0]


def test_the_planner_drives_a_closed_loop_in_the_devkit_simulation(checkpoint: Path) -> None:
    """nuPlan's own loop: log-replayed boxes, the LQR + kinematic-bicycle controller, 15 planner calls."""
    from nuplan.common.actor_state.vehicle_parameters import get_pacifica_parameters
    from nuplan.planning.simulation.controller.motion_model.kinematic_bicycle import KinematicBicycleModel
    from nuplan.planning.simulation.controller.tracker.lqr import LQRTracker
    from nuplan.planning.simulation.controller.two_stage_controller import TwoStageController
    from nuplan.planning.simulation.observation.tracks_observation import TracksObservation
    from nuplan.planning.simulation.runner.simulations_runner import SimulationRunner
    from nuplan.planning.simulation.simulation import Simulation
    from nuplan.planning.simulation.simulation_setup import SimulationSetup
    from nuplan.planning.simulation.simulation_time_controller.step_simulation_time_controller import (
        StepSimulationTimeController,
    )

    scenario = RoadScenario(future_iterations=16)
    tracker = LQRTracker(
        q_longitudinal=[10.0],
        r_longitudinal=[1.0],
        q_lateral=[1.0, 10.0, 0.0],
        r_lateral=[1.0],
        discretization_time=0.1,
        tracking_horizon=10,
        jerk_penalty=1e-4,
        curvature_rate_penalty=1e-2,
        stopping_proportional_gain=0.5,
        stopping_velocity=0.2,
    )
    controller = TwoStageController(scenario, tracker, KinematicBicycleModel(get_pacifica_parameters()))
    clock = StepSimulationTimeController(scenario)
    setup = SimulationSetup(clock, TracksObservation(scenario), controller, scenario)
    planner = FlowDrivePlanner(checkpoint_path=str(checkpoint), num_threads=1)
    report = SimulationRunner(Simulation(setup), pickle.loads(pickle.dumps(planner))).run()
    assert report.succeeded, report.error_message
    planner_report = report.planner_report
    assert isinstance(planner_report, FlowDrivePlannerReport)
    assert len(planner_report.compute_trajectory_runtimes) == 15
    assert planner_report.fallback_flags == [0.0] * 15
    assert len(planner_report.encode_runtimes) == len(planner_report.score_runtimes) == 15
