"""Road scenario families (lane following, leads, speeds, lane changes, overtaking, nudging, pick-up/drop-off,
crossing pedestrians): each takes a numpy Generator and the map style and returns a ScenarioSetup at -2 s."""

from __future__ import annotations

from dataclasses import replace
from typing import Tuple

import numpy as np

from flowdrive_planner.scene import AgentType, StaticObjectType
from flowdrive_planner.world.synthetic.agents import PedestrianWalk, VehicleSpec
from flowdrive_planner.world.synthetic.expert import ExpertIntent
from flowdrive_planner.world.synthetic.family_base import (
    EGO,
    HISTORY_S,
    backward_routes,
    decorate,
    draw_road,
    ego_box,
    lanes_forward,
    road_base,
    speed_limit_of,
)
from flowdrive_planner.world.synthetic.map_styles import MapStyle
from flowdrive_planner.world.synthetic.placement import (
    Occupancy,
    background_road_traffic,
    place_vehicle,
    road_route,
)
from flowdrive_planner.world.synthetic.road_network import RoadNetwork
from flowdrive_planner.world.synthetic.roads import build_road, random_road_spec
from flowdrive_planner.world.synthetic.world import ScenarioSetup


def _free_flow(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    density: Tuple[float, float],
    reserve_ahead: float,
    speed_factor: Tuple[float, float],
    start_speed: Tuple[float, float],
) -> ScenarioSetup:
    """Ego on a random forward lane with free road ahead: traffic ``density`` and the expert's ``speed_factor``
    (fraction of the limit) drawn from their ranges, start speed a ``start_speed`` fraction of its target."""
    lane_k = int(rng.integers(0, lanes_forward(road_network)))
    s0 = float(rng.uniform(20.0, 40.0))
    route, occupancy, specs = road_base(
        rng, road_network, lane_k, s0, float(rng.uniform(*density)), reserve_ahead=reserve_ahead
    )
    factor = float(rng.uniform(*speed_factor))
    speed = factor * speed_limit_of(road_network, route) * float(rng.uniform(*start_speed))
    setup = ScenarioSetup(road_network, ExpertIntent(route, factor), s0, speed, specs)
    return decorate(rng, setup, road_network, route, occupancy)


def following_lane_without_lead(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    return _free_flow(rng, draw_road(rng, style), (0.5, 1.5), 140.0, (0.85, 1.0), (0.8, 1.0))


def _with_lead(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    lead_factor: float,
    gap: float,
    max_speed: float = 40.0,
    density: float = 1.0,
) -> Tuple[ScenarioSetup, Occupancy]:
    lane_k = int(rng.integers(0, lanes_forward(road_network)))
    s0 = float(rng.uniform(20.0, 40.0))
    route, occupancy, specs = road_base(rng, road_network, lane_k, s0, density)
    limit = speed_limit_of(road_network, route)
    lead_speed = min(lead_factor * limit, max_speed)
    lead_length = 4.8
    center = s0 + EGO.front_length + gap + lead_length / 2.0
    spec = VehicleSpec(
        "veh_lead",
        AgentType.VEHICLE,
        route,
        center,
        lead_speed,
        1.9,
        lead_length,
        lead_factor,
        max_speed=max_speed,
    )
    occupancy.add(route, center, lead_length + 8.0)
    specs = [s for s in specs if not (s.lane_ids == route and abs(s.s0 - center) < 15.0)]
    factor = float(rng.uniform(0.9, 1.0))
    ego_speed = min(lead_speed * float(rng.uniform(0.95, 1.1)), factor * limit)
    setup = ScenarioSetup(road_network, ExpertIntent(route, factor), s0, ego_speed, [spec, *specs])
    return decorate(rng, setup, road_network, route, occupancy), occupancy


def following_lane_with_lead(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(rng, style)
    return _with_lead(rng, road_network, float(rng.uniform(0.55, 0.85)), float(rng.uniform(12.0, 35.0)))[0]


def low_magnitude_speed(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(rng, style, speed_limit=float(rng.choice([8.9, 11.2])))
    return _with_lead(rng, road_network, 0.5, float(rng.uniform(6.0, 12.0)), max_speed=float(rng.uniform(1.5, 3.5)))[0]


def stopping_with_lead(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(rng, style, speed_limit=float(rng.choice([11.2, 13.4, 15.6])))
    factor = float(rng.uniform(0.55, 0.8))
    setup, _ = _with_lead(rng, road_network, factor, float(rng.uniform(12.0, 25.0)))
    lead = setup.vehicles[0]
    # The lead's front halts after ~U(3, 5.5) s of driving plus its braking distance.
    travel = lead.v0 * float(rng.uniform(3.0, 5.5)) + lead.v0**2 / (2.0 * 2.0)
    setup.vehicles[0] = replace(lead, stop_s=lead.s0 + lead.length / 2.0 + travel)
    return setup


def high_magnitude_speed(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(rng, style, speed_limit=float(rng.choice([20.1, 22.4, 25.0])))
    return _free_flow(rng, road_network, (0.3, 0.8), 120.0, (0.92, 1.0), (0.93, 1.0))


def near_multiple_vehicles(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(
        rng, style, lanes_forward=int(rng.integers(2, 4)), speed_limit=float(rng.choice([11.2, 13.4, 15.6, 17.9]))
    )
    lanes = lanes_forward(road_network)
    lane_k = int(rng.integers(0, lanes))
    s0 = float(rng.uniform(30.0, 60.0))
    route, occupancy, specs = road_base(rng, road_network, lane_k, s0, float(rng.uniform(2.5, 4.0)))
    limit = speed_limit_of(road_network, route)
    # Dense, slower traffic around the ego on every lane.
    for k in range(lanes):
        lane_route = road_route(road_network, f"r0:0:f{k}")
        for n in range(int(rng.integers(2, 5))):
            center = s0 + float(rng.uniform(-25.0, 45.0))
            factor = float(rng.uniform(0.5, 0.8))
            spec = place_vehicle(
                rng,
                occupancy,
                f"veh_n{k}_{n}",
                lane_route,
                center,
                factor * limit,
                factor,
                margin=4.0 + 0.6 * factor * limit,
            )
            if spec is not None:
                specs.append(spec)
    factor = float(rng.uniform(0.6, 0.85))
    setup = ScenarioSetup(road_network, ExpertIntent(route, factor), s0, factor * limit * 0.9, specs)
    return decorate(rng, setup, road_network, route, occupancy)


def changing_lane(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(rng, style, lanes_forward=int(rng.integers(2, 4)))
    lanes = lanes_forward(road_network)
    lane_k = int(rng.integers(0, lanes))
    side = "right" if lane_k == 0 else ("left" if lane_k == lanes - 1 else str(rng.choice(["left", "right"])))
    target_k = lane_k - 1 if side == "left" else lane_k + 1
    s0 = float(rng.uniform(20.0, 40.0))
    occupancy = Occupancy(road_network)
    occupancy.add(road_route(road_network, f"r0:0:f{target_k}"), s0 + 5.0, 70.0)  # a free gap beside the ego
    route, occupancy, specs = road_base(
        rng, road_network, lane_k, s0, float(rng.uniform(0.5, 1.5)), occupancy=occupancy
    )
    factor = float(rng.uniform(0.85, 1.0))
    intent = ExpertIntent(route, factor, lane_change=(float(rng.uniform(0.3, 3.0)), side))
    speed = factor * speed_limit_of(road_network, route) * float(rng.uniform(0.75, 1.0))
    setup = ScenarioSetup(road_network, intent, s0, speed, specs)
    return decorate(rng, setup, road_network, route, occupancy)


def overtaking_slow_lead(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(
        rng, style, lanes_forward=int(rng.integers(2, 4)), speed_limit=float(rng.choice([13.4, 15.6, 17.9]))
    )
    lanes = lanes_forward(road_network)
    lane_k = int(rng.integers(1, lanes))
    s0 = float(rng.uniform(20.0, 35.0))
    route = road_route(road_network, f"r0:0:f{lane_k}")
    left = road_route(road_network, f"r0:0:f{lane_k - 1}")
    occupancy = Occupancy(road_network)
    ego_box(occupancy, route, s0)
    occupancy.add(left, s0 + 60.0, 200.0)
    limit = speed_limit_of(road_network, route)
    gap = float(rng.uniform(18.0, 35.0))
    lead_speed = float(rng.uniform(3.0, 5.5))
    center = s0 + EGO.front_length + gap + 2.4
    lead = VehicleSpec("veh_slow", AgentType.VEHICLE, route, center, lead_speed, 1.9, 4.8, 1.0, max_speed=lead_speed)
    occupancy.add(route, center, 12.0)
    specs = [lead]
    others = [road_route(road_network, f"r0:0:f{k}") for k in range(lanes) if k not in (lane_k, lane_k - 1)]
    specs += background_road_traffic(rng, road_network, occupancy, others, 0.8, "veh_f")
    specs += background_road_traffic(rng, road_network, occupancy, backward_routes(road_network), 1.0, "veh_o")
    factor = float(rng.uniform(0.85, 1.0))
    setup = ScenarioSetup(
        road_network, ExpertIntent(route, factor, overtake=True), s0, min(lead_speed + 4.0, factor * limit), specs
    )
    return decorate(rng, setup, road_network, route, occupancy)


def nudging_around_parked_vehicle(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network = draw_road(
        rng, style, lanes_forward=1, speed_limit=float(rng.choice([8.9, 11.2, 13.4])), curved=False
    )
    s0 = float(rng.uniform(20.0, 35.0))
    route, occupancy, specs = road_base(rng, road_network, 0, s0, float(rng.uniform(0.3, 0.8)), reserve_ahead=120.0)
    path = road_network.path(route)
    width = road_network.lane_widths[route[0]]
    intrusion = float(rng.uniform(0.4, 1.0))
    s_obstacle = s0 + float(rng.uniform(40.0, 70.0))
    setup = ScenarioSetup(road_network, ExpertIntent(route, float(rng.uniform(0.8, 0.95))), s0, 0.0, specs)
    if rng.random() < 0.65:
        car_width, car_length = 1.9, float(rng.uniform(4.3, 5.0))
        offset = -0.5 * width + intrusion - 0.5 * car_width
        pose = path.frenet_to_global(np.array(s_obstacle), np.array(offset))
        setup.parked.append(("parked_0", (float(pose[0]), float(pose[1]), float(pose[2])), (car_width, car_length)))
    else:
        for n, ds in enumerate(np.arange(0.0, float(rng.uniform(6.0, 14.0)), 3.0)):
            pose = path.frenet_to_global(np.array(s_obstacle + ds), np.array(-0.5 * width + intrusion - 0.25))
            setup.statics.append(
                (StaticObjectType.TRAFFIC_CONE, (float(pose[0]), float(pose[1]), float(pose[2])), (0.5, 0.5))
            )
            del n
    setup.ego_v0 = setup.intent.speed_factor * speed_limit_of(road_network, route) * float(rng.uniform(0.8, 1.0))
    setup.vehicles = [s for s in setup.vehicles if not (s.lane_ids == route and s.s0 > s0)]
    return decorate(rng, setup, road_network, route, occupancy)


def traversing_pickup_dropoff(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    start = float(rng.uniform(60.0, 100.0))
    bay = (start, start + float(rng.uniform(22.0, 35.0)))
    road_network = draw_road(rng, style, speed_limit=float(rng.choice([8.9, 11.2, 13.4])), pickup=bay, curved=False)
    lanes = lanes_forward(road_network)
    s0 = float(rng.uniform(20.0, 40.0))
    route, occupancy, specs = road_base(rng, road_network, lanes - 1, s0, float(rng.uniform(0.5, 1.2)))
    path = road_network.path(route)
    width = road_network.lane_widths[route[0]]
    factor = float(rng.uniform(0.7, 0.9))
    setup = ScenarioSetup(
        road_network, ExpertIntent(route, factor), s0, factor * speed_limit_of(road_network, route) * 0.9, specs
    )
    for n in range(int(rng.integers(1, 3))):
        s = bay[0] + 5.0 + n * 8.0 + float(rng.uniform(0.0, 2.0))
        if s > bay[1] - 4.0:
            break
        pose = path.frenet_to_global(np.array(s), np.array(-(0.5 * width + 1.5)))
        setup.parked.append((f"parked_{n}", (float(pose[0]), float(pose[1]), float(pose[2])), (1.9, 4.6)))
    return decorate(rng, setup, road_network, route, occupancy)


def waiting_for_pedestrian_to_cross(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    spec = random_road_spec(
        rng,
        curved=False,
        lanes_forward=int(rng.integers(1, 3)),
        speed_limit=float(rng.choice([8.9, 11.2, 13.4])),
        style=style,
    )
    width, lanes = spec.lane_width, spec.lanes_forward
    lane_k = int(rng.integers(0, lanes))
    factor = float(rng.uniform(0.75, 0.95))
    speed = factor * spec.speed_limit * float(rng.uniform(0.8, 1.0))
    # Pedestrians cross from one curb (1.2 m outside the road) to the other; offsets are from the f0 centreline.
    right_edge, left_edge = -(lanes - 0.5) * width, 0.5 * width + spec.lanes_backward * width
    from_right = rng.random() < 0.6
    sides = (
        np.array([right_edge - 1.2, left_edge + 1.2]) if from_right else np.array([left_edge + 1.2, right_edge - 1.2])
    )
    walkers = []
    first_start = float(rng.uniform(-1.0, 1.0))
    for n in range(int(rng.integers(1, 4))):
        walk_speed = float(rng.uniform(1.0, 1.4))
        start = first_start + (float(rng.uniform(0.5, 2.5)) if n else 0.0)
        # When the 4 s forecast of the walk first reaches the ego corridor.
        corridor = 0.5 * EGO.width + 1.1
        remaining = max(abs(sides[0] + lane_k * width) - corridor - 4.0 * walk_speed, 0.0)
        walkers.append((walk_speed, start, start + remaining / walk_speed, float(rng.uniform(-1.2, 1.2))))
    enter = min(w[2] for w in walkers)
    # Place the crosswalk so that the ego (at constant speed) is ``trigger`` m before it at that moment: the
    # expert stops at about 1 m/s^2, while an ego keeping its speed reaches the crosswalk with the pedestrian on it.
    trigger = max(speed * 4.0, 20.0)
    s0 = float(rng.uniform(15.0, 30.0))
    crosswalk = s0 + EGO.front_length + 2.0 + trigger + speed * (enter + HISTORY_S)
    road_network = build_road(replace(spec, length=max(300.0, crosswalk + 200.0), crosswalks=(crosswalk,)))
    route, occupancy, specs = road_base(rng, road_network, lane_k, s0, float(rng.uniform(0.3, 0.8)), reserve_ahead=80.0)
    specs = [s for s in specs if s.kind != AgentType.BICYCLE]
    setup = ScenarioSetup(road_network, ExpertIntent(route, factor), s0, speed, specs)
    reference = road_network.path(road_route(road_network, "r0:0:f0"))
    for n, (walk_speed, start, _, shift) in enumerate(walkers):
        points = reference.frenet_to_global(np.full(2, crosswalk + shift), sides)[:, :2]
        setup.walks.append(PedestrianWalk(f"ped_cross_{n}", tuple(map(tuple, points.tolist())), walk_speed, start))
    return decorate(rng, setup, road_network, route, occupancy)
