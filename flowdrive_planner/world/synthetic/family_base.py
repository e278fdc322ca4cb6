"""Shared building blocks of the scenario families: road layouts, the ego's route and box, background traffic
and decoration (sidewalk pedestrians, an oncoming cyclist, roadside objects)."""

from __future__ import annotations

from dataclasses import replace
from typing import List, Optional, Tuple

import numpy as np

from flowdrive_planner.scene import AgentType, StaticObjectType, VehicleParameters
from flowdrive_planner.world.synthetic.agents import VehicleSpec
from flowdrive_planner.world.synthetic.map_styles import MapStyle
from flowdrive_planner.world.synthetic.placement import (
    Occupancy,
    background_road_traffic,
    place_vehicle,
    road_route,
    sidewalk_walkers,
    stop_line_s,
)
from flowdrive_planner.world.synthetic.road_network import RoadNetwork
from flowdrive_planner.world.synthetic.roads import build_road, random_road_spec
from flowdrive_planner.world.synthetic.world import ScenarioSetup

__all__ = [
    "EGO",
    "HISTORY_S",
    "backward_routes",
    "decorate",
    "draw_road",
    "ego_box",
    "lanes_backward",
    "lanes_forward",
    "road_base",
    "speed_limit_of",
]

EGO = VehicleParameters()
HISTORY_S = 2.0


def draw_road(
    rng: np.random.Generator,
    style: MapStyle,
    lanes_forward: Optional[int] = None,
    speed_limit: Optional[float] = None,
    crosswalk: Optional[float] = None,
    pickup: Optional[Tuple[float, float]] = None,
    curved: Optional[bool] = None,
) -> RoadNetwork:
    """A road of the map ``style`` (:func:`random_road_spec`; the given lanes, limit and curvature fixed), long
    enough for the limit, with an optional mid-block crosswalk at arc length ``crosswalk`` [m] and a pick-up /
    drop-off bay ``pickup`` (start, end arc lengths [m])."""
    spec = random_road_spec(rng, curved=curved, lanes_forward=lanes_forward, speed_limit=speed_limit, style=style)
    length = max(300.0, 60.0 + 17.0 * spec.speed_limit + 120.0)
    crosswalks = () if crosswalk is None else (crosswalk,)
    return build_road(replace(spec, length=length, crosswalks=crosswalks, pickup_dropoff=pickup))


def lanes_forward(road_network: RoadNetwork) -> int:
    return sum(1 for lane in road_network.map.lanes if lane.id.startswith("r0:0:f"))


def lanes_backward(road_network: RoadNetwork) -> int:
    return sum(1 for lane in road_network.map.lanes if lane.id.startswith("r0:0:b"))


def backward_routes(road_network: RoadNetwork) -> List[Tuple[str, ...]]:
    last = max(int(lane.id.split(":")[1]) for lane in road_network.map.lanes)
    return [road_route(road_network, f"r0:{last}:b{k}") for k in range(lanes_backward(road_network))]


def ego_box(occupancy: Occupancy, route: Tuple[str, ...], s0: float) -> None:
    occupancy.add(route, s0 + EGO.rear_axle_to_center, EGO.length + 6.0)


def decorate(
    rng: np.random.Generator,
    setup: ScenarioSetup,
    road_network: RoadNetwork,
    route: Tuple[str, ...],
    occupancy: Occupancy,
) -> ScenarioSetup:
    """Sidewalk pedestrians, an oncoming cyclist and roadside objects."""
    limit = min(stop_line_s(road_network, route) - 8.0, 220.0)
    setup.walks += sidewalk_walkers(rng, road_network, route, int(rng.integers(0, 3)), "ped_side_", max_s=limit)
    if road_network.kind in ("straight", "curved") and lanes_backward(road_network) and rng.random() < 0.3:
        routes = backward_routes(road_network)
        outer = routes[-1]
        width = road_network.lane_widths[outer[0]]
        bike = place_vehicle(
            rng,
            occupancy,
            "bike_0",
            outer,
            float(rng.uniform(20.0, 150.0)),
            float(rng.uniform(3.5, 5.5)),
            kind=AgentType.BICYCLE,
            max_speed=float(rng.uniform(3.5, 6.0)),
            lateral_offset=-(0.5 * width - 0.6),
        )
        if bike is not None:
            setup.vehicles.append(bike)
    if rng.random() < 0.3:
        path = road_network.path(route)
        width = road_network.lane_widths[route[0]]
        for n in range(int(rng.integers(1, 4))):
            s = float(rng.uniform(10.0, max(limit, 12.0)))
            right = -(0.5 * width + 1.3 + outer_lanes_right(road_network, route[0]) * width)
            point = path.frenet_to_global(np.array(s), np.array(right))
            kind = StaticObjectType(
                int(
                    rng.choice(
                        [
                            StaticObjectType.TRAFFIC_CONE,
                            StaticObjectType.BARRIER,
                            StaticObjectType.GENERIC_OBJECT,
                            StaticObjectType.CZONE_SIGN,
                        ]
                    )
                )
            )
            size = (0.5, 0.5) if kind == StaticObjectType.TRAFFIC_CONE else (0.6, 1.5)
            setup.statics.append((kind, (float(point[0]), float(point[1]), float(point[2])), size))
            del n
    return setup


def outer_lanes_right(road_network: RoadNetwork, lane_id: str) -> int:
    count, lane = 0, lane_id
    while lane in road_network.right_neighbor:
        lane = road_network.right_neighbor[lane]
        count += 1
    return count


def road_base(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    lane_k: int,
    s0: float,
    density: float,
    reserve_ahead: float = 0.0,
    occupancy: Optional[Occupancy] = None,
) -> Tuple[Tuple[str, ...], Occupancy, List[VehicleSpec]]:
    """Ego route on forward lane ``lane_k``, an occupancy with the ego (and a reserved stretch ahead), and
    background traffic on the other forward lanes, behind the ego and on the backward lanes."""
    route = road_route(road_network, f"r0:0:f{lane_k}")
    occupancy = Occupancy(road_network) if occupancy is None else occupancy
    ego_box(occupancy, route, s0)
    if reserve_ahead > 0:
        occupancy.add(route, s0 + reserve_ahead / 2.0, reserve_ahead)
    specs: List[VehicleSpec] = []
    others = [road_route(road_network, f"r0:0:f{k}") for k in range(lanes_forward(road_network)) if k != lane_k]
    specs += background_road_traffic(rng, road_network, occupancy, others, density, "veh_f")
    specs += background_road_traffic(rng, road_network, occupancy, [route], density * 0.5, "veh_b", (0.0, s0 - 10.0))
    specs += background_road_traffic(rng, road_network, occupancy, backward_routes(road_network), density, "veh_o")
    return route, occupancy, specs


def speed_limit_of(road_network: RoadNetwork, route: Tuple[str, ...]) -> float:
    return float(road_network.lane(route[0]).speed_limit_mps or 13.4)
