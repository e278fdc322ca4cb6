"""The failure taxonomy of a simulated scenario: every infraction with its time, and the first one that explains a
score below 1.

Kinds (:data:`FAILURE_KINDS`), each recorded once per metric (collisions once per at-fault track):

- at-fault collisions (NC, from the score's events), by :func:`classify_collision`: ``rear`` (the ego hits a vehicle
  ahead), ``side``, ``head_on``; ``pedestrian`` for pedestrians **and bicycles** (the devkit's vulnerable road users;
  ``other_type`` says which); ``static`` for static objects;
- ``drivable_area_exit`` (DAC: an ego corner more than 0.3 m outside), ``wrong_way`` (DDC < 1: the 1 s window in
  which the backward progress along the lane first reached 2 m ends), ``no_progress`` (EMP = 0), ``red_light`` (the
  ego box centre crosses the stop line of a connector it then follows while that connector's light is red; not a
  devkit metric, recorded because it explains the collisions that follow it);
- the weighted metrics: ``over_speed`` (SL < 1, first frame over the limit), ``ttc`` (first frame whose
  constant-velocity TTC is below 0.95 s), ``comfort`` (first frame outside a comfort bound) and ``slow_progress``
  (0.2 <= EP < 1). The progress kinds are judged at the end of the scenario: their time is the last frame.

The first infraction (:func:`first_infraction`) is the earliest one of the gravest tier present: tier 0 holds the
multiplier metrics and red lights (they zero or halve the score, or cause what does), tier 1 the weighted metrics,
which precede most collisions (braking, TTC) without being their cause. Equal times keep :data:`FAILURE_KINDS` order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import shapely

from flowdrive_planner.scene import AgentType, TrafficLightStatus
from flowdrive_planner.scoring.states import BoxPoint, ego_box_coords
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.simulation.closed_loop import SimulationResult
from flowdrive_planner.world.synthetic.scenario import Scenario

__all__ = [
    "COLLISION_KINDS",
    "FAILURE_KINDS",
    "Infraction",
    "MetricFrames",
    "classify_collision",
    "first_infraction",
    "red_light_crossings",
    "scenario_infractions",
]

COLLISION_KINDS: Tuple[str, ...] = ("rear", "side", "head_on", "pedestrian", "static")
FAILURE_KINDS: Tuple[str, ...] = (
    *COLLISION_KINDS,
    "drivable_area_exit",
    "wrong_way",
    "red_light",
    "no_progress",
    "over_speed",
    "ttc",
    "comfort",
    "slow_progress",
)
"""Every infraction kind, gravest tier first (tier 1 starts at ``over_speed``)."""
WEIGHTED_KINDS: Tuple[str, ...] = ("over_speed", "ttc", "comfort", "slow_progress")


@dataclass(frozen=True)
class Infraction:
    """One infraction: its kind (:data:`FAILURE_KINDS`), scenario time [s], ego speed then [m/s] and, where there is
    one, the other object's id and type: the track id (``static_<i>`` for static objects) and vehicle / pedestrian /
    bicycle / static for collisions and TTC, the connector id and ``traffic_light`` for red lights."""

    kind: str
    time_s: float
    ego_speed_mps: float
    other_id: Optional[str] = None
    other_type: Optional[str] = None


@dataclass(frozen=True)
class MetricFrames:
    """Where the score's metrics first failed: frame indices of the simulation result (None where it did not).

    ``time_to_collision`` is ``(frame, agent row)`` of the earliest frame with a predicted collision within the bound.
    """

    drivable_area: Optional[int] = None
    driving_direction: Optional[int] = None
    time_to_collision: Optional[Tuple[int, int]] = None
    speed_limit: Optional[int] = None
    comfort: Optional[int] = None


def _wrapped(angle: float) -> float:
    """``angle`` [rad] wrapped to [-pi, pi]."""
    return float(np.arctan2(np.sin(angle), np.cos(angle)))


def classify_collision(
    ego_pose: np.ndarray,
    other_pose: np.ndarray,
    cone_deg: float = 30.0,
    aligned_deg: float = 45.0,
    opposed_deg: float = 135.0,
) -> str:
    """The kind of a collision between the ego and another vehicle, from the box-centre poses ``[3]`` (x, y [m],
    heading [rad]) of both at first contact, in the spirit of the devkit's classification:

    - ``head_on``: the headings are opposed (differ by at least ``opposed_deg``);
    - ``rear``: the ego hits a vehicle ahead: the other centre lies within ``cone_deg`` of the ego heading (seen from
      the ego centre) and the headings agree within ``aligned_deg``;
    - ``side`` otherwise (crossing traffic, side swipes, an ego hit from the side or behind).
    """
    ego = np.asarray(ego_pose, dtype=np.float64)
    other = np.asarray(other_pose, dtype=np.float64)
    heading_gap = abs(_wrapped(float(other[2] - ego[2])))
    if heading_gap >= np.deg2rad(opposed_deg):
        return "head_on"
    delta = other[:2] - ego[:2]
    bearing = abs(_wrapped(float(np.arctan2(delta[1], delta[0])) - float(ego[2])))
    if bearing <= np.deg2rad(cone_deg) and heading_gap <= np.deg2rad(aligned_deg):
        return "rear"
    return "side"


def red_light_crossings(result: SimulationResult, scenario: Scenario) -> List[Tuple[int, str]]:
    """``(frame, connector id)`` of every crossing of a signalled stop line by the ego box centre while red.

    A crossing: the centre passes from behind to beyond the start of a connector's centreline, within half its width
    and with the heading within 45 deg of it. Of the connectors sharing that stop line, the ego follows the one
    whose area holds its centre in the most later frames; a crossing counts when all equally likely ones are red.
    """
    signals = scenario.road_network.signals
    if not signals.lane_ids:
        return []
    center = ego_box_coords(result.ego, scenario.vehicle)[:, BoxPoint.CENTER]  # [F, 2]
    heading = result.ego[:, StateIndex.HEADING]
    status = scenario.light_status[scenario.start_index : scenario.start_index + center.shape[0]]
    crossings: Dict[int, List[int]] = {}
    for column, lane_id in enumerate(signals.lane_ids):
        lane = scenario.road_network.lane(lane_id)
        start = lane.centerline[0]
        tangent = lane.centerline[1] - start
        tangent = tangent / np.linalg.norm(tangent)
        offset = center - start
        along = offset @ tangent
        lateral = offset[:, 1] * tangent[0] - offset[:, 0] * tangent[1]
        half_width = 0.5 * float(np.linalg.norm(lane.left_boundary[0] - lane.right_boundary[0]))
        turn = heading - np.arctan2(tangent[1], tangent[0])
        error = np.abs(np.arctan2(np.sin(turn), np.cos(turn)))
        entered = (along[:-1] < 0.0) & (along[1:] >= 0.0) & (np.abs(lateral[1:]) <= half_width)
        entered &= error[1:] <= np.deg2rad(45.0)
        for index in np.flatnonzero(entered):
            crossings.setdefault(int(index) + 1, []).append(column)
    found: List[Tuple[int, str]] = []
    for frame, columns in sorted(crossings.items()):
        polygons = [scenario.road_network.lane(signals.lane_ids[c]).polygon for c in columns]
        inside = [int(np.count_nonzero(shapely.contains_xy(p, center[frame:, 0], center[frame:, 1]))) for p in polygons]
        likely = [c for c, count in zip(columns, inside) if count == max(inside)]
        if all(status[frame, c] == int(TrafficLightStatus.RED) for c in likely):
            found.append((frame, signals.lane_ids[likely[0]]))
    return found


def _other_of(result: SimulationResult, name: str, frame: int) -> Tuple[str, Optional[np.ndarray]]:
    """Type name and box-centre pose ``[3]`` (None for static objects) of track ``name`` at ``frame``."""
    agents = result.agents
    if name not in agents.track_ids:
        return "static", None
    row = agents.track_ids.index(name)
    return AgentType(int(agents.types[row])).name.lower(), agents.poses[row, frame]


def scenario_infractions(
    result: SimulationResult,
    scenario: Scenario,
    metrics: Mapping[str, float],
    events: Sequence[Tuple[str, str, float]],
    frames: MetricFrames,
) -> Tuple[Infraction, ...]:
    """Every infraction of a scored simulation (``metrics``, at-fault ``events`` and ``frames`` of
    :func:`~flowdrive_planner.world.simulation.score.score_simulation`), in time order."""
    times = result.time_s
    speed = np.hypot(result.ego[:, StateIndex.VELOCITY_X], result.ego[:, StateIndex.VELOCITY_Y])
    center = ego_box_coords(result.ego, scenario.vehicle)[:, BoxPoint.CENTER]
    found: List[Infraction] = []

    def add(kind: str, frame: int, other_id: Optional[str] = None, other_type: Optional[str] = None) -> None:
        found.append(Infraction(kind, float(times[frame]), float(speed[frame]), other_id, other_type))

    for name, _, time_s in events:
        frame = int(np.argmin(np.abs(times - time_s)))
        other_type, pose = _other_of(result, name, frame)
        if pose is None:
            kind = "static"
        elif other_type != "vehicle":
            kind = "pedestrian"
        else:
            ego_pose = np.array([*center[frame], result.ego[frame, StateIndex.HEADING]])
            kind = classify_collision(ego_pose, pose)
        add(kind, frame, name, other_type)
    for kind, first in (
        ("drivable_area_exit", frames.drivable_area),
        ("wrong_way", frames.driving_direction),
        ("over_speed", frames.speed_limit),
        ("comfort", frames.comfort),
    ):
        if first is not None:
            add(kind, first)
    if frames.time_to_collision is not None:
        first, row = frames.time_to_collision
        add("ttc", first, result.agents.track_ids[row], AgentType(int(result.agents.types[row])).name.lower())
    for first, connector in red_light_crossings(result, scenario)[:1]:
        add("red_light", first, connector, "traffic_light")
    last = len(times) - 1
    if metrics["making_progress"] < 1.0:
        add("no_progress", last)
    elif metrics["progress"] < 1.0:
        add("slow_progress", last)
    return tuple(sorted(found, key=lambda item: (item.time_s, FAILURE_KINDS.index(item.kind))))


def first_infraction(infractions: Sequence[Infraction]) -> Optional[Infraction]:
    """The earliest infraction of the gravest tier present (module docstring), or None without any."""
    if not infractions:
        return None
    tier = min(int(item.kind in WEIGHTED_KINDS) for item in infractions)
    chosen = [item for item in infractions if int(item.kind in WEIGHTED_KINDS) == tier]
    return min(chosen, key=lambda item: (item.time_s, FAILURE_KINDS.index(item.kind)))
