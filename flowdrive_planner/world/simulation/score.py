"""The nuPlan closed-loop score (CLS) of a simulated scenario, with the devkit's metric definitions over the whole
driven history (``reference/devkit_pdm.md`` A.6, B.2):

``score = NC * DAC * DDC * EMP * (5 EP + 5 TTC + 4 SL + 2 C) / 16``

- NC, no at-fault collision: first contact per track, classified stopped-ego / stopped-track / rear / front /
  lateral; at fault: stopped track, front, lateral while in several lanes or off-road. Any at-fault collision with
  a vehicle or vulnerable road user gives 0; objects give ``1 - n / 2``.
- DAC, drivable area: 0 when an ego corner is ever more than 0.3 m outside the drivable area.
- DDC, driving direction: the most negative progress along the occupied lane in any 1 s window; below 2 m gives
  1, below 6 m 0.5, else 0.
- EP, progress along the expert route: ``min(1, max(ego, 2) / max(expert, 2))`` (0 if ego < -2 m); EMP (making
  progress) is 1 when that ratio is >= 0.2.
- TTC: 0 when the constant-velocity time to collision (ego and agents, 3 s at 0.1 s) is ever below 0.95 s.
- SL, speed limit: ``max(0, 1 - integral of overspeed dt / (2.23 m/s * duration))``.
- C, comfort: the six comfort bounds on the centre accelerations (Savitzky-Golay windows 8 / 15).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import shapely
from shapely.geometry import LineString

from flowdrive_planner.boxes import box_corners, boxes_overlap
from flowdrive_planner.scene import AgentType, VehicleParameters
from flowdrive_planner.scoring.collisions import CollisionType
from flowdrive_planner.scoring.comfort import ComfortBounds
from flowdrive_planner.scoring.driven_comfort import closed_loop_comfort
from flowdrive_planner.scoring.states import BoxPoint, ego_box_coords
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.simulation.closed_loop import SimulationResult
from flowdrive_planner.world.simulation.failures import Infraction, MetricFrames, first_infraction, scenario_infractions
from flowdrive_planner.world.simulation.timing import PlannerTiming, planner_timing
from flowdrive_planner.world.synthetic.path import ReferencePath
from flowdrive_planner.world.synthetic.scenario import Scenario

__all__ = [
    "METRIC_NAMES",
    "ScenarioScore",
    "ScoreConfig",
    "scenario_score_from_dict",
    "score_simulation",
    "type_rows",
    "type_table",
]

METRIC_NAMES: Tuple[str, ...] = (
    "no_at_fault_collisions",
    "drivable_area_compliance",
    "driving_direction_compliance",
    "making_progress",
    "progress",
    "time_to_collision",
    "speed_limit_compliance",
    "comfort",
)
MULTIPLIERS = ("no_at_fault_collisions", "drivable_area_compliance", "driving_direction_compliance", "making_progress")
WEIGHTS = {"progress": 5.0, "time_to_collision": 5.0, "speed_limit_compliance": 4.0, "comfort": 2.0}


@dataclass(frozen=True)
class ScoreConfig:
    """Devkit thresholds (SI units)."""

    stopped_speed: float = 0.05  # collision classification [m/s]
    behind_angle_deg: float = 150.0
    drivable_tolerance_m: float = 0.3
    direction_window_s: float = 1.0
    direction_compliance_m: float = 2.0
    direction_violation_m: float = 6.0
    progress_threshold_m: float = 2.0
    making_progress_ratio: float = 0.2
    ttc_horizon_s: float = 3.0
    ttc_step_s: float = 0.1
    ttc_bound_s: float = 0.95
    ttc_stopped_speed: float = 5e-3
    overspeed_scale_mps: float = 2.23
    comfort: ComfortBounds = field(default_factory=ComfortBounds)


@dataclass(frozen=True)
class ScenarioScore:
    """The score of one simulated scenario: ``metrics`` (name -> value, :data:`METRIC_NAMES`) and ``score``;
    ``events`` lists at-fault collisions as ``(track id, CollisionType name, time [s])``; ``infractions`` every
    infraction in time order and ``failure`` the first one when the score is below 1
    (:mod:`~flowdrive_planner.world.simulation.failures`); ``planner_timing`` the planner's step times
    (:mod:`~flowdrive_planner.world.simulation.timing`; not compared: equal scores of two runs compare equal)."""

    token: str
    scenario_type: str
    planner: str
    reactive: bool
    metrics: Dict[str, float]
    score: float
    events: Tuple[Tuple[str, str, float], ...] = ()
    failure: Optional[Infraction] = None
    infractions: Tuple[Infraction, ...] = ()
    planner_timing: Optional[PlannerTiming] = field(default=None, compare=False)


def scenario_score_from_dict(values: Mapping[str, Any]) -> ScenarioScore:
    """The :class:`ScenarioScore` of one entry of a results file's ``scenarios`` (``dataclasses.asdict`` of one,
    through JSON: lists where the dataclass holds tuples).

    Raises:
        KeyError / TypeError: a field is missing or the entry is not a mapping.
    """
    failure = values.get("failure")
    timing = values.get("planner_timing")
    return ScenarioScore(
        token=str(values["token"]),
        scenario_type=str(values["scenario_type"]),
        planner=str(values["planner"]),
        reactive=bool(values["reactive"]),
        metrics={str(name): float(value) for name, value in values["metrics"].items()},
        score=float(values["score"]),
        events=tuple((str(track), str(kind), float(time)) for track, kind, time in values.get("events", ())),
        failure=None if failure is None else Infraction(**failure),
        infractions=tuple(Infraction(**item) for item in values.get("infractions", ())),
        planner_timing=None if timing is None else PlannerTiming(**timing),
    )


def _abs_bearing(states: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Angle [rad] between the ego heading and the direction from the rear axle to ``points`` (same leading shape)."""
    delta = points - states[..., :2]
    angle = np.arctan2(delta[..., 1], delta[..., 0]) - states[..., StateIndex.HEADING]
    return np.abs(np.arctan2(np.sin(angle), np.cos(angle)))


def _lane_context(
    result: SimulationResult, scenario: Scenario, center: np.ndarray, corners: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame: the tangent heading [rad] and speed limit [m/s] of the lane holding the ego centre (the one
    best aligned with the ego heading; NaN when off every lane) and the "several lanes" flag."""
    lanes = scenario.road_network.map.lanes
    frames = center.shape[0]
    tangent = np.full(frames, np.nan)
    limit = np.full(frames, np.nan)
    polygons = np.array([lane.polygon for lane in lanes], dtype=object)
    tree = shapely.STRtree(polygons)
    pairs = tree.query(shapely.points(center), predicate="intersects")
    heading = result.ego[:, StateIndex.HEADING]
    best = np.full(frames, np.inf)
    for frame, lane_index in zip(*pairs):
        line = lanes[lane_index].centerline
        offsets = line - center[frame]
        nearest = int(np.argmin(np.einsum("pd,pd->p", offsets, offsets)))
        step = line[min(nearest + 1, len(line) - 1)] - line[max(nearest - 1, 0)]
        direction = float(np.arctan2(step[1], step[0]))
        error = abs(float(np.arctan2(np.sin(direction - heading[frame]), np.cos(direction - heading[frame]))))
        if error < best[frame]:
            best[frame] = error
            tangent[frame] = direction
            lane_limit = lanes[lane_index].speed_limit_mps
            limit[frame] = np.inf if lane_limit is None else lane_limit
    corner_pairs = tree.query(shapely.points(corners.reshape(-1, 2)), predicate="intersects")
    hits = np.zeros((frames, 4, len(lanes)), dtype=bool)
    hits.reshape(-1, len(lanes))[corner_pairs[0], corner_pairs[1]] = True
    touched = hits.any(axis=1).sum(axis=-1)
    whole = hits.all(axis=1).any(axis=-1)
    return tangent, limit, (touched > 1) & ~whole


def _collisions(
    result: SimulationResult,
    coords: np.ndarray,
    several_lanes: np.ndarray,
    off_road: np.ndarray,
    scenario: Scenario,
    config: ScoreConfig,
) -> Tuple[float, List[Tuple[str, str, float]], Dict[str, int]]:
    """NC score, at-fault events and, per track id, the frame of a not-at-fault first contact."""
    ego_box = coords[:, :4]
    agents = result.agents
    names: List[str] = list(agents.track_ids)
    kinds: List[str] = ["vru" if t != AgentType.VEHICLE else "vehicle" for t in agents.types]
    boxes = [box_corners(agents.poses[..., :2], agents.poses[..., 2], agents.sizes)] if len(agents) else []
    speeds = [np.hypot(agents.velocities[..., 0], agents.velocities[..., 1])] if len(agents) else []
    valid = [agents.valid] if len(agents) else []
    statics = scenario.static_objects
    if len(statics):
        frames = coords.shape[0]
        corners = box_corners(statics.poses[:, :2], statics.poses[:, 2], statics.sizes)
        boxes.append(np.broadcast_to(corners[:, None], (len(statics), frames, 4, 2)))
        speeds.append(np.zeros((len(statics), frames)))
        valid.append(np.ones((len(statics), frames), dtype=bool))
        names += [f"static_{i}" for i in range(len(statics))]
        kinds += ["object"] * len(statics)
    events: List[Tuple[str, str, float]] = []
    ignored: Dict[str, int] = {}
    if not boxes:
        return 1.0, events, ignored
    all_boxes = np.concatenate(boxes)
    hits = boxes_overlap(ego_box[None], all_boxes) & np.concatenate(valid)
    counts = {"vehicle": 0, "vru": 0, "object": 0}
    ego_speed = np.hypot(result.ego[:, StateIndex.VELOCITY_X], result.ego[:, StateIndex.VELOCITY_Y])
    track_speed = np.concatenate(speeds)
    for row in np.flatnonzero(hits.any(axis=1)):
        frame = int(np.argmax(hits[row]))
        track_center = all_boxes[row, frame].mean(axis=0)
        if ego_speed[frame] <= config.stopped_speed:
            kind = CollisionType.STOPPED_EGO_COLLISION
        elif track_speed[row, frame] <= config.stopped_speed:
            kind = CollisionType.STOPPED_TRACK_COLLISION
        elif _abs_bearing(result.ego[frame], track_center) > np.deg2rad(config.behind_angle_deg):
            kind = CollisionType.ACTIVE_REAR_COLLISION
        else:
            bumper = LineString([coords[frame, BoxPoint.FRONT_LEFT], coords[frame, BoxPoint.FRONT_RIGHT]])
            front = bumper.intersects(
                shapely.polygons(np.concatenate([all_boxes[row, frame], all_boxes[row, frame, :1]]))
            )
            kind = CollisionType.ACTIVE_FRONT_COLLISION if front else CollisionType.ACTIVE_LATERAL_COLLISION
        at_fault = kind in (CollisionType.STOPPED_TRACK_COLLISION, CollisionType.ACTIVE_FRONT_COLLISION) or (
            kind == CollisionType.ACTIVE_LATERAL_COLLISION and (several_lanes[frame] or off_road[frame])
        )
        if at_fault:
            counts[kinds[row]] += 1
            events.append((names[row], kind.name, float(result.time_s[frame])))
        else:
            ignored[names[row]] = frame
    score = (0.0 if counts["vehicle"] or counts["vru"] else 1.0) * max(0.0, 1.0 - counts["object"] / 2.0)
    return score, events, ignored


def _time_to_collision(
    result: SimulationResult,
    coords: np.ndarray,
    at_fault_frames: Sequence[int],
    ignored: Dict[str, int],
    config: ScoreConfig,
) -> Tuple[float, Optional[Tuple[int, int]]]:
    """1 when the constant-velocity TTC stays >= the bound at every moving frame, else 0; the (frame, agent row) of
    the earliest violation (None at an at-fault collision)."""
    if at_fault_frames:
        return 0.0, None
    agents = result.agents
    if not len(agents):
        return 1.0, None
    ego = result.ego
    speed = np.hypot(ego[:, StateIndex.VELOCITY_X], ego[:, StateIndex.VELOCITY_Y])
    heading = ego[:, StateIndex.HEADING]
    ego_velocity = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)  # [F, 2]
    horizons = np.arange(1, round(config.ttc_horizon_s / config.ttc_step_s) + 1) * config.ttc_step_s
    corners = box_corners(agents.poses[..., :2], agents.poses[..., 2], agents.sizes)  # [Na, F, 4, 2]
    center = coords[:, BoxPoint.CENTER]
    distance = np.linalg.norm(agents.poses[..., :2] - center[None], axis=-1)  # [Na, F]
    relative = np.linalg.norm(agents.velocities - ego_velocity[None], axis=-1)
    behind = _abs_bearing(ego[None], agents.poses[..., :2]) > np.deg2rad(config.behind_angle_deg)
    relevant = agents.valid & ~behind & (speed[None] > config.ttc_stopped_speed)
    relevant &= distance < relative * config.ttc_horizon_s + 12.0
    for name, frame in ignored.items():
        if name in agents.track_ids:
            relevant[agents.track_ids.index(name), frame:] = False
    rows, frames = np.nonzero(relevant)
    if not rows.size:
        return 1.0, None
    shift = horizons[None, :, None, None]
    ego_future = coords[frames, None, :4] + ego_velocity[frames, None, None] * shift  # [P, H, 4, 2]
    agent_future = corners[rows, frames][:, None] + agents.velocities[rows, frames][:, None, None] * shift
    collide = np.any(boxes_overlap(ego_future, agent_future)[:, horizons < config.ttc_bound_s], axis=1)  # [P]
    if not np.any(collide):
        return 1.0, None
    first = int(np.argmin(np.where(collide, frames, frames.max() + 1)))
    return 0.0, (int(frames[first]), int(rows[first]))


def _route_progress(path: ReferencePath, points: np.ndarray) -> float:
    """Progress [m] along ``path`` of a trajectory of points ``[F, 2]`` (windowed, continuous projection)."""
    s_values = []
    s, _ = path.project(points[:1])
    current = float(s[0])
    for point in points[::5]:
        s, _ = path.project(point[None], current - 15.0, current + 30.0)
        current = float(s[0])
        s_values.append(current)
    s, _ = path.project(points[-1:], current - 15.0, current + 30.0)
    return float(s[0]) - s_values[0]


def _comfort(
    result: SimulationResult, vehicle: VehicleParameters, bounds: ComfortBounds
) -> Tuple[float, Optional[int]]:
    """1 when every comfort bound holds at every frame, else 0 and the first frame outside one."""
    dt = float(np.mean(np.diff(result.time_s)))
    inside = closed_loop_comfort(result.ego, dt, vehicle.rear_axle_to_center, bounds)  # [F]
    return (1.0, None) if np.all(inside) else (0.0, int(np.argmin(inside)))


def score_simulation(
    result: SimulationResult, scenario: Scenario, config: ScoreConfig = ScoreConfig()
) -> ScenarioScore:
    """The closed-loop score of ``result`` (simulated on ``scenario``)."""
    vehicle = scenario.vehicle
    coords = ego_box_coords(result.ego, vehicle)  # [F, 5, 2]
    center = coords[:, BoxPoint.CENTER]
    tangent, limit, several_lanes = _lane_context(result, scenario, center, coords[:, :4])
    distance = shapely.distance(scenario.road_network.drivable_union(), shapely.points(coords[:, :4].reshape(-1, 2)))
    off_road = (distance.reshape(-1, 4) > 1e-6).any(axis=1)
    outside = distance > config.drivable_tolerance_m  # [F * 4]
    dac = 0.0 if np.any(outside) else 1.0

    nc, events, ignored = _collisions(result, coords, several_lanes, off_road, scenario, config)

    displacement = np.diff(center, axis=0)
    along = np.where(
        np.isnan(tangent[1:]),
        0.0,
        displacement[:, 0] * np.cos(np.nan_to_num(tangent[1:]))
        + displacement[:, 1] * np.sin(np.nan_to_num(tangent[1:])),
    )
    window = max(round(config.direction_window_s / float(np.mean(np.diff(result.time_s)))), 1)
    sums = np.convolve(along, np.ones(window), mode="valid") if along.size >= window else along.sum(keepdims=True)
    worst = -float(min(sums.min(initial=0.0), 0.0))
    ddc = 1.0 if worst < config.direction_compliance_m else (0.5 if worst < config.direction_violation_m else 0.0)
    backward = -sums >= config.direction_compliance_m  # window j ends at frame j + window

    path = scenario.road_network.path(scenario.intent.lane_ids)
    expert_center = ego_box_coords(
        scenario.ego[scenario.start_index : scenario.start_index + len(result.time_s)], vehicle
    )
    ego_progress = _route_progress(path, center)
    expert_progress = _route_progress(path, expert_center[:, BoxPoint.CENTER])
    threshold = config.progress_threshold_m
    if ego_progress < -threshold:
        ratio = 0.0
    else:
        ratio = min(1.0, max(ego_progress, threshold) / max(expert_progress, threshold))
    emp = 1.0 if ratio >= config.making_progress_ratio else 0.0

    ttc, ttc_frame = _time_to_collision(result, coords, [round(e[2] * 10) for e in events], ignored, config)

    speed = np.hypot(result.ego[:, StateIndex.VELOCITY_X], result.ego[:, StateIndex.VELOCITY_Y])
    overspeed = np.where(np.isfinite(limit), np.maximum(speed - np.nan_to_num(limit, posinf=1e9), 0.0), 0.0)
    duration = float(result.time_s[-1] - result.time_s[0])
    dt = float(np.mean(np.diff(result.time_s)))
    sl = max(0.0, 1.0 - float(np.sum(overspeed[1:]) * dt) / (config.overspeed_scale_mps * max(duration, dt)))

    comfort, comfort_frame = _comfort(result, vehicle, config.comfort)
    metrics = {
        "no_at_fault_collisions": nc,
        "drivable_area_compliance": dac,
        "driving_direction_compliance": ddc,
        "making_progress": emp,
        "progress": ratio,
        "time_to_collision": ttc,
        "speed_limit_compliance": sl,
        "comfort": comfort,
    }
    multiplier = float(np.prod([metrics[name] for name in MULTIPLIERS]))
    weighted = sum(WEIGHTS[name] * metrics[name] for name in WEIGHTS) / sum(WEIGHTS.values())
    frames = MetricFrames(
        int(np.argmax(outside)) // 4 if dac < 1.0 else None,
        min(int(np.argmax(backward)) + window, along.size) if ddc < 1.0 else None,
        ttc_frame,
        1 + int(np.argmax(overspeed[1:] > 0.0)) if sl < 1.0 else None,
        comfort_frame,
    )
    infractions = scenario_infractions(result, scenario, metrics, events, frames)
    score = multiplier * weighted
    return ScenarioScore(
        result.token,
        result.scenario_type,
        result.planner,
        result.reactive,
        metrics,
        score,
        tuple(events),
        first_infraction(infractions) if score < 1.0 else None,
        infractions,
        planner_timing(result.planner_time_s, result.planner_cpu_time_s),
    )


def type_table(scores: Sequence[ScenarioScore]) -> Dict[str, Dict[str, float]]:
    """Per scenario type (plus "all"): the number of scenarios, the mean score and every mean metric."""
    return type_rows([(item.scenario_type, item.score, item.metrics) for item in scores])


def type_rows(entries: Sequence[Tuple[str, float, Mapping[str, float]]]) -> Dict[str, Dict[str, float]]:
    """:func:`type_table` of ``(scenario type, score, metrics)`` triples (e.g. read back from results files)."""
    groups: Dict[str, List[Tuple[str, float, Mapping[str, float]]]] = {}
    for entry in entries:
        groups.setdefault(entry[0], []).append(entry)
    table: Dict[str, Dict[str, float]] = {}
    for name, items in [*sorted(groups.items()), ("all", list(entries))]:
        if not items:
            continue
        row: Dict[str, float] = {"count": float(len(items)), "score": float(np.mean([i[1] for i in items]))}
        for metric in METRIC_NAMES:
            row[metric] = float(np.mean([i[2][metric] for i in items]))
        table[name] = row
    return table
