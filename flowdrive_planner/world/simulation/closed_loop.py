"""The closed-loop runner: 15 s at 0.1 s, the planner's trajectory tracked by the LQR + kinematic bicycle
(:func:`flowdrive_planner.scoring.tracker.simulate`, the devkit's two-stage controller), agents replayed from the
log or driven by IDM.

Each step: build the scene (2 s of ego and agent history, current lights), ask the planner, interpolate its
trajectory at 0.1 s, track it for one step from the true ego state, advance the agents. The wall and CPU time
of every planner call and the wall time of every step are recorded (:mod:`~flowdrive_planner.world.simulation.timing`
summarizes them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.scene import AgentTracks, EgoState, Scene
from flowdrive_planner.scoring.tracker import TrackerConfig, simulate
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.validation import check_int
from flowdrive_planner.world.simulation.agents import LogReplayAgents, make_agents
from flowdrive_planner.world.simulation.interface import (
    SimInput,
    SimPlanner,
    SimSetup,
    SimTrajectory,
)
from flowdrive_planner.world.synthetic.scenario import HISTORY_FRAMES, SCENARIO_STEPS, STEP_S, Scenario

__all__ = ["SimulationConfig", "SimulationResult", "run_scenario", "scene_at"]


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of :func:`run_scenario`.

    Attributes:
        reactive: IDM agents instead of log replay.
        steps: simulated steps of ``STEP_S`` (150 = 15 s).
        reference_poses: trajectory poses (at 0.1 s) handed to the tracker each step (>= tracking horizon + 2).
        tracker: LQR + bicycle parameters.
        record_plans: keep every planned trajectory in the result (for rendering).
    """

    reactive: bool = False
    steps: int = SCENARIO_STEPS
    reference_poses: int = 16
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    record_plans: bool = False

    def __post_init__(self) -> None:
        check_types(self)
        check_int("SimulationConfig.steps", self.steps, minimum=1, maximum=SCENARIO_STEPS)
        check_int("SimulationConfig.reference_poses", self.reference_poses, minimum=self.tracker.tracking_horizon + 2)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated scenario from scenario time 0.

    Attributes:
        token / scenario_type: the scenario.
        planner: planner name.
        reactive: agent mode.
        time_s: ``[S+1]`` times [s] (0 ... 15).
        ego: ``[S+1, 11]`` simulated ego states (StateIndex order).
        agents: agent tracks over the ``S+1`` frames.
        plans: the planned trajectories (empty unless recorded).
        planner_time_s: ``[S]`` wall time of each planner call [s] (``time.perf_counter``).
        planner_cpu_time_s: ``[S]`` process CPU time of each planner call [s] (``time.process_time``: every thread
            of the process, so above the wall time with several torch threads); None when not measured.
        step_time_s: ``[S]`` wall time of each whole closed-loop step [s] (scene building, the planner call,
            tracking, agents); None when not measured.
    """

    token: str
    scenario_type: str
    planner: str
    reactive: bool
    time_s: np.ndarray
    ego: np.ndarray
    agents: AgentTracks
    plans: Tuple[SimTrajectory, ...]
    planner_time_s: np.ndarray
    planner_cpu_time_s: Optional[np.ndarray] = None
    step_time_s: Optional[np.ndarray] = None


def _ego_history(states: np.ndarray, times: np.ndarray, scenario: Scenario) -> EgoState:
    return EgoState(
        time_s=times,
        rear_axle=states[:, StateIndex.X : StateIndex.HEADING + 1],
        velocity=states[:, StateIndex.VELOCITY_X : StateIndex.VELOCITY_Y + 1],
        acceleration=states[:, StateIndex.ACCELERATION_X : StateIndex.ACCELERATION_Y + 1],
        steering_angle=states[:, StateIndex.STEERING_ANGLE],
        yaw_rate=states[:, StateIndex.ANGULAR_VELOCITY],
        vehicle=scenario.vehicle,
    )


def run_scenario(
    scenario: Scenario, planner: SimPlanner, config: SimulationConfig = SimulationConfig()
) -> SimulationResult:
    """Simulate ``planner`` in closed loop on ``scenario``."""
    start = scenario.start_index
    end = start + config.steps
    states = np.array(scenario.ego[: end + 1], dtype=np.float64)  # log before start, simulated after
    agents = make_agents(scenario, config.reactive)
    planner.initialize(
        SimSetup(scenario.road_network.map, scenario.route_roadblock_ids, scenario.mission_goal, scenario.road_network)
    )
    offsets = np.arange(config.reference_poses) * STEP_S
    plans: List[SimTrajectory] = []
    timings = np.zeros(config.steps)
    cpu_timings = np.zeros(config.steps)
    step_timings = np.zeros(config.steps)
    for iteration in range(config.steps):
        step_tic = time.perf_counter()
        index = start + iteration
        first = max(0, index - HISTORY_FRAMES + 1)
        now = float(scenario.time_s[index])
        scene = Scene(
            ego=_ego_history(states[first : index + 1], scenario.time_s[first : index + 1], scenario),
            agents=agents.window(index),
            static_objects=scenario.static_objects,
            map=scenario.road_network.map,
            traffic_lights=scenario.traffic_lights(index),
            route_roadblock_ids=scenario.route_roadblock_ids,
        )
        tic, cpu_tic = time.perf_counter(), time.process_time()
        trajectory = planner.compute_trajectory(SimInput(iteration, now, scene, states[index].copy()))
        timings[iteration] = time.perf_counter() - tic
        cpu_timings[iteration] = time.process_time() - cpu_tic
        if config.record_plans:
            plans.append(trajectory)
        reference = trajectory.interpolate(now + offsets)
        tracked = simulate(reference[None], states[index], scenario.vehicle, STEP_S, config.tracker)
        agents.step(index, states[index])
        states[index + 1] = tracked[0, 1]
        step_timings[iteration] = time.perf_counter() - step_tic
    return SimulationResult(
        token=scenario.token,
        scenario_type=scenario.scenario_type,
        planner=planner.name(),
        reactive=config.reactive,
        time_s=scenario.time_s[start : end + 1],
        ego=states[start : end + 1],
        agents=_full_window(agents, start, end),
        plans=tuple(plans),
        planner_time_s=timings,
        planner_cpu_time_s=cpu_timings,
        step_time_s=step_timings,
    )


def _full_window(agents: LogReplayAgents, start: int, end: int) -> AgentTracks:
    """All agents (none dropped) over frames ``start ... end``."""
    frames = slice(start, end + 1)
    return AgentTracks(
        agents.track_ids,
        agents.types,
        agents.poses[:, frames],
        agents.velocities[:, frames],
        agents.sizes[:, frames],
        agents.valid[:, frames],
    )


def scene_at(result: SimulationResult, scenario: Scenario, step: int) -> Scene:
    """The scene the planner saw at ``step`` of ``result`` (history from the log before scenario time 0)."""
    if not 0 <= step < result.ego.shape[0]:
        raise ValueError(f"scene_at.step: expected 0 <= step < {result.ego.shape[0]}, got {step}")
    start = scenario.start_index
    index = start + step
    first = max(0, index - HISTORY_FRAMES + 1)
    ego = np.concatenate([scenario.ego[:start], result.ego])
    log, simulated = scenario.agents, result.agents
    frames = slice(first, index + 1)

    def joined(name: str) -> np.ndarray:
        return np.concatenate([getattr(log, name)[:, :start], getattr(simulated, name)], axis=1)[:, frames]

    valid = joined("valid")
    keep = np.flatnonzero(valid.any(axis=1))
    agents = AgentTracks(
        tuple(log.track_ids[i] for i in keep),
        log.types[keep],
        joined("poses")[keep],
        joined("velocities")[keep],
        joined("sizes")[keep],
        valid[keep],
    )
    return Scene(
        ego=_ego_history(ego[frames], scenario.time_s[frames], scenario),
        agents=agents,
        static_objects=scenario.static_objects,
        map=scenario.road_network.map,
        traffic_lights=scenario.traffic_lights(index),
        route_roadblock_ids=scenario.route_roadblock_ids,
    )
