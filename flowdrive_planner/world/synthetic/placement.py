"""Placement helpers for scenario families: routes through the lane graph, lane occupancy, vehicle sizes,
background traffic and sidewalk pedestrians."""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.scene import AgentType, TrafficLightStatus
from flowdrive_planner.world.synthetic.agents import IDMParameters, PedestrianWalk, VehicleSpec
from flowdrive_planner.world.synthetic.maneuvers import extend_lanes
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = [
    "Occupancy",
    "approach_lanes",
    "background_road_traffic",
    "junction_route",
    "lane_length",
    "road_route",
    "sidewalk_walkers",
    "stop_line_s",
    "vehicle_size",
]


def lane_length(road_network: RoadNetwork, lane_id: str) -> float:
    """Centreline length [m]."""
    return float(np.sum(np.linalg.norm(np.diff(road_network.lane(lane_id).centerline, axis=0), axis=-1)))


def vehicle_size(rng: np.random.Generator) -> Tuple[float, float]:
    """(width, length) [m] of a car (90 %) or a van / truck."""
    if rng.random() < 0.9:
        return float(rng.uniform(1.75, 2.05)), float(rng.uniform(4.2, 5.2))
    return float(rng.uniform(2.2, 2.5)), float(rng.uniform(6.0, 9.0))


def driver_idm(rng: np.random.Generator) -> IDMParameters:
    """IDM parameters of a background driver."""
    return IDMParameters(
        accel_max=float(rng.uniform(1.0, 1.8)),
        decel_comfort=float(rng.uniform(1.8, 2.5)),
        decel_max=8.0,
        headway_s=float(rng.uniform(1.2, 1.8)),
        min_gap_m=float(rng.uniform(2.0, 3.0)),
    )


def road_route(road_network: RoadNetwork, first_lane: str) -> Tuple[str, ...]:
    """``first_lane`` followed by its (straight-preferred) successors to the end of the map."""
    return tuple(extend_lanes(road_network, [first_lane], min_length=1e9))


def approach_lanes(road_network: RoadNetwork, movement: str) -> List[str]:
    """Lanes that end at a connector with ``movement``, sorted by id."""
    return sorted(
        lane.id
        for lane in road_network.map.lanes
        if not lane.is_connector
        and movement in road_network.successors_by_movement(lane.id)
        and road_network.movements.get(road_network.successors_by_movement(lane.id)[movement]) == movement
    )


def junction_route(road_network: RoadNetwork, approach: str, movement: str) -> Tuple[str, ...]:
    """All lanes upstream of ``approach`` (to the arm end), the connector with ``movement`` and the exit arm."""
    upstream: List[str] = [approach]
    while road_network.lane(upstream[0]).predecessors:
        previous = road_network.lane(upstream[0]).predecessors[0]
        if road_network.lane(previous).is_connector or previous in upstream:
            break
        upstream.insert(0, previous)
    connector = road_network.successors_by_movement(approach)[movement]
    return tuple(extend_lanes(road_network, [*upstream, connector], min_length=1e9))


def stop_line_s(road_network: RoadNetwork, route: Sequence[str]) -> float:
    """Arc length [m] of the first connector start along ``route`` (the stop line), or the route length."""
    total = 0.0
    for lane_id in route:
        if road_network.lane(lane_id).is_connector:
            return total
        total += lane_length(road_network, lane_id)
    return total


class Occupancy:
    """Longitudinal intervals taken on each lane, to place vehicles without overlap."""

    def __init__(self, road_network: RoadNetwork) -> None:
        self.road_network = road_network
        self.taken: Dict[str, List[Tuple[float, float]]] = {}

    def _pieces(self, route: Sequence[str], low: float, high: float) -> List[Tuple[str, float, float]]:
        pieces, start = [], 0.0
        for lane_id in route:
            length = lane_length(self.road_network, lane_id)
            if high >= start and low <= start + length:
                pieces.append((lane_id, max(low, start) - start, min(high, start + length) - start))
            start += length
        return pieces

    def is_free(self, route: Sequence[str], center: float, length: float, margin: float) -> bool:
        """True when ``[center - length/2 - margin, center + length/2 + margin]`` is free on ``route``."""
        for lane_id, low, high in self._pieces(route, center - length / 2 - margin, center + length / 2 + margin):
            if any(low < b and high > a for a, b in self.taken.get(lane_id, [])):
                return False
        return True

    def add(self, route: Sequence[str], center: float, length: float) -> None:
        """Mark the box ``[center -+ length/2]`` on ``route`` as taken."""
        for lane_id, low, high in self._pieces(route, center - length / 2, center + length / 2):
            self.taken.setdefault(lane_id, []).append((low, high))


def place_vehicle(
    rng: np.random.Generator,
    occupancy: Occupancy,
    track_id: str,
    route: Tuple[str, ...],
    center: float,
    speed: float,
    speed_factor: float = 1.0,
    margin: float = 4.0,
    kind: AgentType = AgentType.VEHICLE,
    **overrides: object,
) -> Optional[VehicleSpec]:
    """A vehicle spec at ``center`` [m] on ``route`` if the spot is free (then marked taken), else None."""
    if kind == AgentType.BICYCLE:
        width, length = 0.7, 1.8
    else:
        width, length = vehicle_size(rng)
    if not occupancy.is_free(route, center, length, margin):
        return None
    occupancy.add(route, center, length)
    fields: Dict[str, object] = dict(
        track_id=track_id,
        kind=kind,
        lane_ids=route,
        s0=center,
        v0=speed,
        width=width,
        length=length,
        speed_factor=speed_factor,
        idm=driver_idm(rng),
    )
    fields.update(overrides)
    return VehicleSpec(**fields)  # type: ignore[arg-type]


def background_road_traffic(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    occupancy: Occupancy,
    routes: Sequence[Tuple[str, ...]],
    density: float,
    prefix: str,
    s_range: Tuple[float, float] = (5.0, 1e9),
) -> List[VehicleSpec]:
    """Vehicles on each route, about ``density`` per 100 m, free-flowing near the speed limit."""
    specs: List[VehicleSpec] = []
    for route_index, route in enumerate(routes):
        length = sum(lane_length(road_network, lane) for lane in route)
        count = int(rng.poisson(density * length / 100.0))
        for n in range(count):
            center = float(rng.uniform(max(s_range[0], 5.0), min(s_range[1], length - 20.0)))
            limit = road_network.lane(route[0]).speed_limit_mps or 13.4
            factor = float(rng.uniform(0.7, 1.0))
            speed = factor * limit * float(rng.uniform(0.85, 1.0))
            spec = place_vehicle(
                rng, occupancy, f"{prefix}{route_index}_{n}", route, center, speed, factor, margin=6.0 + 0.8 * speed
            )
            if spec is not None:
                specs.append(spec)
    return specs


def junction_traffic(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    occupancy: Occupancy,
    status0: Dict[str, int],
    exclude: Sequence[str],
    per_arm: float,
    prefix: str,
) -> List[VehicleSpec]:
    """Vehicles approaching the intersection on every approach lane (random movements); those facing a red or
    yellow light at the start are slow enough to stop (or queued at the line)."""
    specs: List[VehicleSpec] = []
    approaches = sorted(
        {lane for movement in ("straight", "left", "right") for lane in approach_lanes(road_network, movement)}
    )
    for index, approach in enumerate(approaches):
        if approach in exclude:
            continue
        movements = sorted(road_network.successors_by_movement(approach))
        for n in range(int(rng.poisson(per_arm))):
            movement = str(rng.choice(movements))
            route = junction_route(road_network, approach, movement)
            stop = stop_line_s(road_network, route)
            connector = road_network.successors_by_movement(approach)[movement]
            red = status0.get(connector, int(TrafficLightStatus.GREEN)) != TrafficLightStatus.GREEN
            center = float(rng.uniform(10.0, stop - 8.0))
            limit = road_network.lane(approach).speed_limit_mps or 13.4
            factor = float(rng.uniform(0.7, 1.0))
            speed = factor * limit * float(rng.uniform(0.8, 1.0))
            if red:
                room = stop - center - 6.0
                speed = float(min(speed, np.sqrt(2.0 * 1.5 * max(room, 0.0))))
            spec = place_vehicle(
                rng, occupancy, f"{prefix}{index}_{n}", route, center, speed, factor, margin=5.0 + 0.8 * speed
            )
            if spec is not None:
                specs.append(spec)
    return specs


def sidewalk_walkers(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    route: Tuple[str, ...],
    count: int,
    prefix: str,
    distance: float = 2.2,
    max_s: float = 1e9,
) -> List[PedestrianWalk]:
    """Pedestrians walking along the right side of ``route`` (up to ``max_s`` [m] along it), ``distance`` [m]
    beyond the right edge of the rightmost lane beside it."""
    path = road_network.path(route)
    lane = route[0]
    outer = 0
    while lane in road_network.right_neighbor:
        lane = road_network.right_neighbor[lane]
        outer += 1
    width = road_network.lane_widths.get(route[0], 3.5)
    walkers = []
    for n in range(count):
        span = float(rng.uniform(25.0, 50.0))
        start = float(rng.uniform(0.0, max(min(path.length, max_s) - span, 1.0)))
        grid = np.linspace(start, start + span, 8)
        if rng.random() < 0.5:
            grid = grid[::-1]
        points = path.frenet_to_global(grid, np.full(grid.shape, -(0.5 * width + outer * width + distance)))[:, :2]
        walkers.append(
            PedestrianWalk(
                f"{prefix}{n}",
                tuple(map(tuple, points.tolist())),
                float(rng.uniform(1.0, 1.6)),
                float(rng.uniform(-2.0, 6.0)),
            )
        )
    return walkers
