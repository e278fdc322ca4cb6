"""Baseline planners of the embedded world and the planner registry.

- ``expert``: the rule-based expert that drove the logs (it knows the scenario's intent: route lanes, planned
  lane change, overtaking), re-planning from the simulated state every step.
- ``idm``: lane following with IDM along the route's lanes (red lights and crosswalks respected; no lane
  changes, no nudging).
- ``constant_velocity``: straight ahead at the current speed.

- ``flowdrive`` / ``flowdrive_star``: :class:`~.flowdrive.FlowDriveSimPlanner` around a
  ``FlowDriveCore`` loaded from ``options["checkpoint"]``.
- ``pdm_closed``: :class:`~.pdm_closed.PdmClosedSimPlanner`, tuplan_garage's rule-based PDM-Closed from the scene
  alone (no road network, expert or intent).

The devkit's Hydra names are accepted too (:data:`PLANNER_ALIASES`: ``flow_drive`` -> ``flowdrive``,
``flow_drive_star`` -> ``flowdrive_star``). Other planners are named ``"package.module:factory"``; the factory is
called with the scenario and the options mapping and must return an
:class:`~flowdrive_planner.world.simulation.interface.SimPlanner`.
"""

from __future__ import annotations

import importlib
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.scene import AgentType, MapView, Scene
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.simulation.interface import (
    SimInput,
    SimPlanner,
    SimSetup,
    SimTrajectory,
)
from flowdrive_planner.world.synthetic.agents import ObstacleKind, Obstacles
from flowdrive_planner.world.synthetic.expert import ExpertDriver, ExpertIntent
from flowdrive_planner.world.synthetic.maneuvers import extend_lanes
from flowdrive_planner.world.synthetic.road_network import RoadNetwork
from flowdrive_planner.world.synthetic.scenario import Scenario

__all__ = [
    "PLANNERS",
    "PLANNER_ALIASES",
    "ConstantVelocitySimPlanner",
    "ExpertSimPlanner",
    "IDMSimPlanner",
    "canonical_planner_name",
    "make_planner",
    "route_lane_sequence",
    "scene_obstacles",
]

PLAN_STEPS = 80  # 8 s at 0.1 s
PLAN_DT = 0.1

_KIND = {
    int(AgentType.VEHICLE): ObstacleKind.VEHICLE,
    int(AgentType.PEDESTRIAN): ObstacleKind.PEDESTRIAN,
    int(AgentType.BICYCLE): ObstacleKind.BICYCLE,
}


def scene_obstacles(scene: Scene) -> Obstacles:
    """Agents valid in the current frame and static objects of ``scene`` as obstacle rows."""
    agents, statics = scene.agents, scene.static_objects
    rows = np.flatnonzero(agents.valid[:, -1]) if len(agents) and agents.num_frames else np.zeros(0, np.int64)
    parts = []
    if rows.size:
        parts.append(
            Obstacles(
                tuple(agents.track_ids[i] for i in rows),
                np.array([int(_KIND[int(agents.types[i])]) for i in rows]),
                agents.poses[rows, -1, :2],
                agents.poses[rows, -1, 2],
                agents.velocities[rows, -1],
                agents.sizes[rows, -1, 0],
                agents.sizes[rows, -1, 1],
            )
        )
    parts.append(Obstacles.from_static_objects(statics))
    return Obstacles.concatenate(parts)


def route_lane_sequence(map_view: MapView, route_roadblock_ids: Sequence[str], pose: np.ndarray) -> Tuple[str, ...]:
    """A lane sequence along the route from the lane that best contains ``pose`` [3]: the nearest on-route lane
    whose direction agrees with the heading, then successors on the route (longest chain)."""
    route = list(dict.fromkeys(route_roadblock_ids))
    on_route = [lane for lane in map_view.lanes if lane.roadblock_id in set(route)]
    if not on_route:
        raise ValueError("route_lane_sequence: no lane of the map lies on the route")
    best, best_cost = on_route[0].id, np.inf
    for lane in on_route:
        offsets = lane.centerline - pose[:2]
        nearest = int(np.argmin(np.einsum("pd,pd->p", offsets, offsets)))
        step = lane.centerline[min(nearest + 1, len(lane.centerline) - 1)] - lane.centerline[max(nearest - 1, 0)]
        heading_error = abs(float(np.angle(np.exp(1j * (np.arctan2(step[1], step[0]) - pose[2])))))
        cost = float(np.linalg.norm(offsets[nearest])) + 5.0 * heading_error
        if cost < best_cost:
            best, best_cost = lane.id, cost
    order = {roadblock: i for i, roadblock in enumerate(route)}

    def chain(lane_id: str, depth: int) -> List[str]:
        if depth > 60:
            return [lane_id]
        lane = map_view.lane(lane_id)
        options = [
            s
            for s in lane.successors
            if map_view.lane(s).roadblock_id in order
            and order[map_view.lane(s).roadblock_id] >= order[lane.roadblock_id]
        ]
        tails = [chain(s, depth + 1) for s in options]
        return [lane_id, *max(tails, key=len, default=[])]

    return tuple(chain(best, 0))


def _road_network(initialization: SimSetup) -> RoadNetwork:
    if not isinstance(initialization.road_network, RoadNetwork):
        raise ValueError("SimSetup.road_network: expected a synthetic RoadNetwork for this planner, got none")
    return initialization.road_network


class _DriverPlanner(SimPlanner):
    """Shared plumbing of the expert and IDM baselines (an :class:`ExpertDriver` behind the interface)."""

    def __init__(self) -> None:
        self.driver: Optional[ExpertDriver] = None

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        if self.driver is None:
            raise ValueError(f"{self.name()}: compute_trajectory called before initialize")
        scene, state = planner_input.scene, planner_input.ego_state
        lights = {lane_id: int(status) for lane_id, status in scene.traffic_lights.status.items()}
        curvature = float(np.tan(state[StateIndex.STEERING_ANGLE]) / scene.ego.vehicle.wheel_base)
        plan = self.driver.plan(
            state[: StateIndex.HEADING + 1],
            float(state[StateIndex.VELOCITY_X]),
            float(state[StateIndex.ACCELERATION_X]),
            planner_input.time_s,
            scene_obstacles(scene),
            lights,
            PLAN_STEPS,
            curvature,
        )
        return SimTrajectory(plan.time_s, plan.poses)


class ExpertSimPlanner(_DriverPlanner):
    """The rule-based expert with the scenario's intent."""

    def __init__(self, intent: ExpertIntent) -> None:
        super().__init__()
        self.intent = intent

    def name(self) -> str:
        return "expert"

    def initialize(self, initialization: SimSetup) -> None:
        self.driver = ExpertDriver(_road_network(initialization), self.intent)


class IDMSimPlanner(_DriverPlanner):
    """IDM lane following along the route (speed limit, curves, leads, red lights, crosswalks)."""

    def __init__(self) -> None:
        super().__init__()
        self._initialization: Optional[SimSetup] = None

    def name(self) -> str:
        return "idm"

    def initialize(self, initialization: SimSetup) -> None:
        self._initialization = initialization
        self.driver = None

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        if self.driver is None:
            if self._initialization is None:
                raise ValueError("idm: compute_trajectory called before initialize")
            road_network = _road_network(self._initialization)
            lanes = route_lane_sequence(
                road_network.map, self._initialization.route_roadblock_ids, planner_input.ego_state[:3]
            )
            lanes = tuple(extend_lanes(road_network, list(lanes)))
            self.driver = ExpertDriver(road_network, ExpertIntent(lanes, 1.0, nudge=False))
        return super().compute_trajectory(planner_input)


class ConstantVelocitySimPlanner(SimPlanner):
    """Straight ahead along the current heading at the current speed."""

    def name(self) -> str:
        return "constant_velocity"

    def initialize(self, initialization: SimSetup) -> None:
        del initialization

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        state = planner_input.ego_state
        speed = float(np.hypot(state[StateIndex.VELOCITY_X], state[StateIndex.VELOCITY_Y]))
        offsets = np.arange(PLAN_STEPS + 1) * PLAN_DT
        heading = float(state[StateIndex.HEADING])
        poses = np.stack(
            [
                state[StateIndex.X] + speed * offsets * np.cos(heading),
                state[StateIndex.Y] + speed * offsets * np.sin(heading),
                np.full(offsets.shape, heading),
            ],
            -1,
        )
        return SimTrajectory(planner_input.time_s + offsets, poses)


def _flowdrive(mode: str) -> Callable[[Scenario, Mapping[str, str]], SimPlanner]:
    def factory(scenario: Scenario, options: Mapping[str, str]) -> SimPlanner:
        del scenario
        from flowdrive_planner.world.simulation.flowdrive import flowdrive_planner  # torch and the model: lazily

        return flowdrive_planner(mode, options)

    return factory


def _pdm_closed(scenario: Scenario, options: Mapping[str, str]) -> SimPlanner:
    from flowdrive_planner.world.simulation.pdm_closed import pdm_closed_planner  # the planning core: lazily

    return pdm_closed_planner(scenario, options)


# name -> factory(scenario, options); options are strings from the command line (e.g. checkpoint=PATH).
PLANNERS: Dict[str, Callable[[Scenario, Mapping[str, str]], SimPlanner]] = {
    "expert": lambda scenario, options: ExpertSimPlanner(scenario.intent),
    "idm": lambda scenario, options: IDMSimPlanner(),
    "constant_velocity": lambda scenario, options: ConstantVelocitySimPlanner(),
    "flowdrive": _flowdrive("flowdrive"),
    "flowdrive_star": _flowdrive("flowdrive_star"),
    "pdm_closed": _pdm_closed,
}


# The planners' names in the devkit's Hydra configs (``planner=flow_drive_star``) -> their names here.
PLANNER_ALIASES: Dict[str, str] = {"flow_drive": "flowdrive", "flow_drive_star": "flowdrive_star"}


def canonical_planner_name(name: str) -> str:
    """``name`` with a Hydra alias (:data:`PLANNER_ALIASES`) replaced by the registered name; any other name as
    given."""
    return PLANNER_ALIASES.get(name, name)


def make_planner(name: str, scenario: Scenario, options: Optional[Mapping[str, str]] = None) -> SimPlanner:
    """A planner for ``scenario``: a registered name (or its Hydra alias, :data:`PLANNER_ALIASES`) or
    ``"package.module:factory"`` (called with the scenario and the options mapping)."""
    options = dict(options or {})
    name = canonical_planner_name(name)
    if name in PLANNERS:
        return PLANNERS[name](scenario, options)
    if ":" in name:
        module_name, attribute = name.split(":", 1)
        factory = getattr(importlib.import_module(module_name), attribute)
        planner = factory(scenario, options)
        if not isinstance(planner, SimPlanner):
            raise ValueError(f"make_planner: {name} returned {type(planner).__name__}, expected an SimPlanner")
        return planner
    raise ValueError(
        f"make_planner.name: expected one of {sorted(PLANNERS)} (or {sorted(PLANNER_ALIASES)}) or 'module:factory', "
        f"got {name!r}"
    )
