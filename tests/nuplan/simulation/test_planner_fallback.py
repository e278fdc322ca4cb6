"""FlowDrivePlanner's failed steps: one warning, a brake plan from the last finite ego state (never from the map
origin), a stationary plan when the brake itself fails, conversion and planning time booked where they were spent."""

from __future__ import annotations

import logging
import math
from collections import deque
from pathlib import Path
from typing import Any, List, Optional

import pytest

pytest.importorskip("nuplan")

import numpy as np
from nuplan.common.actor_state.state_representation import TimePoint
from nuplan.planning.simulation.history.simulation_history_buffer import SimulationHistoryBuffer
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput
from nuplan.planning.simulation.simulation_time_controller.simulation_iteration import SimulationIteration
from nuplan.planning.simulation.trajectory.interpolated_trajectory import InterpolatedTrajectory

import flowdrive_planner.nuplan.simulation.planner as planner_module
from flowdrive_planner.model import save_checkpoint
from flowdrive_planner.nuplan.simulation.ego_fallback import (
    is_finite_ego_state,
    newest_finite_ego_state,
    retimed_ego_state,
    stationary_ego_states,
)
from flowdrive_planner.nuplan.simulation.planner import FlowDrivePlanner
from tests.nuplan.devkit_world import RoadScenario, ego_state, simulation_input
from tests.planning.scenes import small_net

START_X = 12.0  # [m] ego stays away from the map origin (y = -1.75 m, x > 12 m)
STEP_US = 100_000


class FakeClock:
    """``time`` for the planner module: ``perf_counter`` reads ``now`` [s], which the patched calls advance."""

    def __init__(self) -> None:
        self.now = 100.0

    def perf_counter(self) -> float:
        return self.now


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "small.pt", small_net(0))


@pytest.fixture()
def world() -> tuple:
    return simulation_input(RoadScenario(start_x=START_X))


def _planner(checkpoint: Path, initialization: PlannerInitialization) -> FlowDrivePlanner:
    planner = FlowDrivePlanner(checkpoint_path=str(checkpoint), mode="flowdrive", num_threads=1)
    planner.initialize(initialization)
    return planner


def _fail_core(planner: FlowDrivePlanner, monkeypatch: pytest.MonkeyPatch, clock: Optional[FakeClock] = None) -> None:
    def failing_plan(scene: Any, generator: Any = None) -> Any:
        if clock is not None:
            clock.now += 2.0
        raise RuntimeError("core exploded")

    monkeypatch.setattr(planner.core, "plan", failing_plan)


def _next_input(current_input: PlannerInput, buffer: Any, steps: int = 1) -> PlannerInput:
    """The input ``steps`` iterations after ``current_input`` with ``buffer`` as its history."""
    now = current_input.iteration.time_us + steps * STEP_US
    iteration = SimulationIteration(TimePoint(now), current_input.iteration.index + steps)
    return PlannerInput(iteration, buffer, current_input.traffic_light_data)


def _with_current(current_input: PlannerInput, state: Any) -> PlannerInput:
    """``current_input``'s history (22 frames) with ``state`` appended as the next iteration's current state."""
    history = current_input.history
    buffer = SimulationHistoryBuffer(
        deque(history.ego_states, maxlen=len(history)), deque(history.observations, maxlen=len(history))
    )
    buffer.append(state, history.current_state[1])
    return _next_input(current_input, buffer)


def _buffer(states: List[Any], observation: Any) -> SimulationHistoryBuffer:
    """A history of ``states`` (oldest first), each with ``observation``."""
    return SimulationHistoryBuffer(deque(states), deque([observation] * len(states)))


def _empty_history(current_input: PlannerInput) -> SimulationHistoryBuffer:
    buffer = _buffer(current_input.history.ego_states, current_input.history.current_state[1])
    buffer.ego_state_buffer.clear()
    buffer.observation_buffer.clear()
    return buffer


def _poses(trajectory: Any) -> np.ndarray:
    return np.array([[s.rear_axle.x, s.rear_axle.y, s.rear_axle.heading] for s in trajectory.get_sampled_trajectory()])


def _assert_brakes_from(trajectory: Any, state: Any, time_us: int) -> None:
    """81 states at 0.1 s from ``time_us``, braking at 3 m/s^2 straight ahead from ``state``'s pose and speed."""
    assert isinstance(trajectory, InterpolatedTrajectory)
    sampled = trajectory.get_sampled_trajectory()
    assert len(sampled) == 81
    np.testing.assert_array_equal([s.time_us for s in sampled], time_us + np.arange(81) * STEP_US)
    poses = _poses(trajectory)
    pose = np.array([state.rear_axle.x, state.rear_axle.y, state.rear_axle.heading])
    np.testing.assert_allclose(poses[0], pose, atol=1e-12)
    speed = state.dynamic_car_state.rear_axle_velocity_2d.x
    travelled = poses[-1, :2] - pose[:2]
    direction = np.array([math.cos(pose[2]), math.sin(pose[2])])
    np.testing.assert_allclose(travelled, direction * speed**2 / 6.0, rtol=1e-6, atol=1e-9)


def _warnings(caplog: pytest.LogCaptureFixture) -> List[logging.LogRecord]:
    return [record for record in caplog.records if record.levelno >= logging.WARNING]


# ------------------------------------------------------------------------------------------------------------------
def test_a_failing_conversion_is_booked_as_conversion_time(
    checkpoint: Path, world: tuple, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    clock = FakeClock()
    monkeypatch.setattr(planner_module, "time", clock)

    def failing_conversion(*args: Any) -> Any:
        clock.now += 5.0
        raise KeyError("no such map object")

    monkeypatch.setattr(planner._converter, "from_planner_input", failing_conversion)
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(current_input)
    current = current_input.history.current_state[0]
    _assert_brakes_from(trajectory, current, current.time_us)
    assert trajectory.get_sampled_trajectory()[0] is current
    assert len(_warnings(caplog)) == 1 and "KeyError" in caplog.text and "a brake plan" in caplog.text
    report = planner.generate_planner_report()
    assert report.scene_conversion_runtimes == [5.0] and report.planning_runtimes == [0.0]
    assert report.fallback_flags == [1.0]


def test_a_failing_core_is_booked_as_planning_time_and_brakes_from_the_current_state(
    checkpoint: Path, world: tuple, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    clock = FakeClock()
    monkeypatch.setattr(planner_module, "time", clock)
    _fail_core(planner, monkeypatch, clock)
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(current_input)
    current = current_input.history.current_state[0]
    _assert_brakes_from(trajectory, current, current.time_us)
    assert len(_warnings(caplog)) == 1 and "core exploded" in caplog.text
    report = planner.generate_planner_report()
    assert report.scene_conversion_runtimes == [0.0] and report.planning_runtimes == [2.0]
    assert report.fallback_flags == [1.0]


@pytest.mark.parametrize(
    "broken",
    [
        {"x": math.nan},
        {"heading": math.inf},
        {"vx": math.nan},
        {"ax": -math.inf},
        {"yaw_rate": math.nan},
    ],
    ids=["nan-x", "inf-heading", "nan-speed", "inf-acceleration", "nan-yaw-rate"],
)
def test_a_non_finite_current_state_brakes_from_the_previous_finite_state(
    checkpoint: Path, world: tuple, broken: dict, caplog: pytest.LogCaptureFixture
) -> None:
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    previous = current_input.history.current_state[0]
    values = {"x": START_X + 0.8, "y": previous.rear_axle.y, "heading": 0.0, "vx": 8.0}
    values.update(broken)
    state = ego_state(time_us=previous.time_us + STEP_US, **values)
    step = _with_current(current_input, state)
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(step)
    # the previous state (not the map origin), re-stamped to this iteration's time
    _assert_brakes_from(trajectory, previous, step.iteration.time_us)
    assert abs(_poses(trajectory)[0, 1]) > 1.0
    assert len(_warnings(caplog)) == 1 and "re-stamped" in caplog.text
    assert planner.generate_planner_report().fallback_flags == [1.0]


@pytest.mark.parametrize("history", ["empty", "none", "object", "all-nan"])
def test_a_malformed_history_brakes_from_the_last_finite_state_of_an_earlier_step(
    checkpoint: Path, world: tuple, history: str, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    _fail_core(planner, monkeypatch)
    planner.compute_trajectory(current_input)  # a step with a finite history
    last = current_input.history.current_state[0]
    if history == "empty":
        buffer: Any = _empty_history(current_input)
    elif history == "all-nan":
        nan_state = ego_state(math.nan, math.nan, math.nan, math.nan, last.time_us + 2 * STEP_US)
        buffer = _buffer([nan_state] * 3, current_input.history.current_state[1])
    else:
        buffer = None if history == "none" else object()
    step = _next_input(current_input, buffer, steps=3)
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(step)
    _assert_brakes_from(trajectory, last, step.iteration.time_us)
    assert len(_warnings(caplog)) == 1
    assert planner.generate_planner_report().fallback_flags == [1.0, 1.0]


@pytest.mark.parametrize("history", ["empty", "none", "all-nan"])
def test_no_finite_ego_state_at_all_is_a_clear_error(checkpoint: Path, world: tuple, history: str) -> None:
    """Nothing finite in the history and no earlier step of this scenario (initialize() forgets the last one)."""
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    planner.compute_trajectory(current_input)
    planner.initialize(initialization)  # a new scenario: the earlier state is not ego's any more
    if history == "empty":
        buffer: Any = _empty_history(current_input)
    elif history == "all-nan":
        buffer = _buffer([ego_state(math.nan, 0.0, 0.0, 1.0, 0)], current_input.history.current_state[1])
    else:
        buffer = None
    with pytest.raises(ValueError, match="no finite ego state exists to brake from"):
        planner.compute_trajectory(_next_input(current_input, buffer))


def test_a_failing_brake_builder_gives_a_stationary_plan_at_the_current_pose(
    checkpoint: Path, world: tuple, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)
    _fail_core(planner, monkeypatch)

    def failing_brake(*args: Any, **kwargs: Any) -> np.ndarray:
        raise FloatingPointError("brake broke")

    monkeypatch.setattr(planner_module, "brake_plan", failing_brake)
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(current_input)
    _assert_stationary(trajectory, current_input.history.current_state[0])
    assert len(_warnings(caplog)) == 1
    assert "core exploded" in caplog.text and "stationary plan" in caplog.text and "brake broke" in caplog.text
    assert planner.generate_planner_report().fallback_flags == [1.0]


def test_a_plan_that_cannot_become_devkit_states_falls_back_to_a_stationary_plan(
    checkpoint: Path, world: tuple, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """The core plans, but the output conversion fails for its plan and for the brake plan alike."""
    current_input, initialization = world
    planner = _planner(checkpoint, initialization)

    def failing_states(*args: Any, **kwargs: Any) -> list:
        raise ValueError("no devkit states today")

    monkeypatch.setattr(planner_module, "plan_to_ego_states", failing_states)
    with caplog.at_level(logging.WARNING):
        trajectory = planner.compute_trajectory(current_input)
    _assert_stationary(trajectory, current_input.history.current_state[0])
    assert len(_warnings(caplog)) == 1 and caplog.text.count("no devkit states today") == 2
    assert planner.generate_planner_report().fallback_flags == [1.0]


def _assert_stationary(trajectory: Any, current: Any) -> None:
    sampled = trajectory.get_sampled_trajectory()
    assert isinstance(trajectory, InterpolatedTrajectory) and len(sampled) == 81 and sampled[0] is current
    np.testing.assert_array_equal([s.time_us for s in sampled], current.time_us + np.arange(81) * STEP_US)
    np.testing.assert_array_equal(_poses(trajectory), np.repeat(_poses(trajectory)[:1], 81, axis=0))
    assert all(s.dynamic_car_state.rear_axle_velocity_2d.x == 0.0 for s in sampled[1:])


# ------------------------------------------------------------------------------------------------------------------
def test_finite_states_are_told_apart_and_retimed_and_held() -> None:
    good = ego_state(3.0, -1.0, 0.5, 4.0, 1_000, ax=0.5, yaw_rate=0.1, steering=0.02)
    assert is_finite_ego_state(good)
    assert not is_finite_ego_state(ego_state(3.0, math.nan, 0.5, 4.0, 1_000))
    assert not is_finite_ego_state(ego_state(3.0, -1.0, 0.5, 4.0, 1_000, steering=math.inf))
    assert not is_finite_ego_state(object()) and not is_finite_ego_state(None)
    bad = ego_state(math.nan, 0.0, 0.0, 0.0, 2_000)

    class History:
        def __init__(self) -> None:
            self.ego_states = [good, bad]

    assert newest_finite_ego_state(History()) is good
    assert newest_finite_ego_state(None) is None and newest_finite_ego_state(42) is None
    moved = retimed_ego_state(good, 5_000)
    assert moved.time_us == 5_000 and moved.rear_axle == good.rear_axle
    assert moved.dynamic_car_state.rear_axle_velocity_2d.x == pytest.approx(4.0)
    assert moved.dynamic_car_state.rear_axle_acceleration_2d.x == pytest.approx(0.5)
    assert moved.tire_steering_angle == good.tire_steering_angle
    held = stationary_ego_states(good, np.array([0.0, 0.1, 0.2]))
    assert held[0] is good and [s.time_us for s in held] == [1_000, 101_000, 201_000]
    assert all(s.rear_axle == good.rear_axle for s in held)
    with pytest.raises(ValueError, match="stationary_ego_states"):
        stationary_ego_states(good, np.array([0.0]))
