"""Intersection scenario families (starting turns, traffic-light traversal) and stationary-in-traffic: each
takes a numpy Generator and the map style and returns a ScenarioSetup at -2 s."""

from __future__ import annotations

from dataclasses import replace
from typing import List, Optional, Tuple

import numpy as np

from flowdrive_planner.world.synthetic.agents import VehicleSpec
from flowdrive_planner.world.synthetic.expert import ExpertIntent
from flowdrive_planner.world.synthetic.family_base import (
    EGO,
    HISTORY_S,
    backward_routes,
    decorate,
    draw_road,
    ego_box,
    lanes_forward,
)
from flowdrive_planner.world.synthetic.intersections import build_intersection, random_intersection_spec
from flowdrive_planner.world.synthetic.map_styles import MapStyle
from flowdrive_planner.world.synthetic.placement import (
    Occupancy,
    approach_lanes,
    background_road_traffic,
    junction_route,
    junction_traffic,
    place_vehicle,
    road_route,
    stop_line_s,
)
from flowdrive_planner.world.synthetic.road_network import RoadNetwork
from flowdrive_planner.world.synthetic.world import ScenarioSetup


def _junction(
    rng: np.random.Generator, style: MapStyle, movement: str, arms: Optional[int] = None
) -> Tuple[RoadNetwork, str]:
    """A junction of the map ``style`` (4 arms with probability 0.65 unless ``arms`` is given) and a random
    approach lane with a ``movement`` connector."""
    count = int(arms if arms is not None else (4 if rng.random() < 0.65 else 3))
    road_network = build_intersection(random_intersection_spec(rng, count, style))
    candidates = approach_lanes(road_network, movement)
    return road_network, str(rng.choice(candidates))


def _red_span(road_network: RoadNetwork, connector: str) -> float:
    """Longest red time [s] before the green of ``connector`` starts (one cycle sampled at 0.1 s)."""
    plan = road_network.signals.with_green_at(connector, 0.0)
    times = np.arange(-plan.cycle_s, 0.0, 0.1)
    column = plan.lane_ids.index(connector)
    status = plan.status_array(times)[::-1, column]
    not_red = np.flatnonzero(status != 2)
    return float(not_red[0] * 0.1) if not_red.size else plan.cycle_s


def _at_line(
    rng: np.random.Generator,
    road_network: RoadNetwork,
    approach: str,
    movement: str,
    green_at: float,
    queue: int,
    moving_speed: float = 0.0,
) -> ScenarioSetup:
    """Ego on ``approach`` for ``movement``: stopped behind ``queue`` stopped vehicles at the line (or, with
    ``moving_speed`` > 0, approaching) with the connector turning green at ``green_at`` [s]."""
    route = junction_route(road_network, approach, movement)
    connector = road_network.successors_by_movement(approach)[movement]
    green_at = min(green_at, _red_span(road_network, connector) - HISTORY_S - 1.0)
    road_network = replace(road_network, signals=road_network.signals.with_green_at(connector, green_at))
    stop = stop_line_s(road_network, route)
    occupancy = Occupancy(road_network)
    specs: List[VehicleSpec] = []
    front = stop - 1.0
    for n in range(queue):
        movements = sorted(road_network.successors_by_movement(approach))
        spec = place_vehicle(
            rng,
            occupancy,
            f"veh_q{n}",
            junction_route(road_network, approach, str(rng.choice(movements))),
            front - 2.5,
            0.0,
            float(rng.uniform(0.8, 1.0)),
            margin=0.5,
        )
        if spec is None:
            break
        spec = replace(spec, s0=front - spec.length / 2.0)
        specs.append(spec)
        front = spec.s0 - spec.length / 2.0 - float(rng.uniform(2.5, 3.5))
    if moving_speed > 0:
        s0 = max(stop - moving_speed * float(rng.uniform(2.5, 4.5)) - EGO.front_length, 5.0)
    else:
        s0 = front - EGO.front_length
    ego_box(occupancy, route, s0)
    status0 = road_network.signals.status_at(-HISTORY_S)
    specs += junction_traffic(
        rng, road_network, occupancy, {k: int(v) for k, v in status0.items()}, [], float(rng.uniform(0.5, 1.5)), "veh_j"
    )
    factor = float(rng.uniform(0.85, 1.0))
    setup = ScenarioSetup(road_network, ExpertIntent(route, factor), s0, moving_speed, specs)
    return decorate(rng, setup, road_network, route, occupancy)


def starting_left_turn(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network, approach = _junction(rng, style, "left")
    return _at_line(rng, road_network, approach, "left", float(rng.uniform(0.3, 2.5)), int(rng.integers(0, 2)))


def starting_right_turn(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network, approach = _junction(rng, style, "right")
    return _at_line(rng, road_network, approach, "right", float(rng.uniform(0.3, 2.5)), int(rng.integers(0, 2)))


def starting_straight_traffic_light_intersection_traversal(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    road_network, approach = _junction(rng, style, "straight")
    if rng.random() < 0.5:
        return _at_line(rng, road_network, approach, "straight", float(rng.uniform(0.3, 2.5)), int(rng.integers(0, 2)))
    limit = road_network.lane(approach).speed_limit_mps or 13.4
    return _at_line(
        rng,
        road_network,
        approach,
        "straight",
        -float(rng.uniform(1.0, 4.0)),
        0,
        moving_speed=limit * float(rng.uniform(0.6, 0.9)),
    )


def stationary_in_traffic(rng: np.random.Generator, style: MapStyle) -> ScenarioSetup:
    if rng.random() < 0.6:
        movement = str(rng.choice(["straight", "straight", "left", "right"]))
        road_network, approach = _junction(rng, style, movement)
        return _at_line(rng, road_network, approach, movement, float(rng.uniform(12.0, 22.0)), int(rng.integers(1, 4)))
    road_network = draw_road(rng, style, speed_limit=float(rng.choice([8.9, 11.2, 13.4, 15.6])))
    lane_k = int(rng.integers(0, lanes_forward(road_network)))
    route = road_route(road_network, f"r0:0:f{lane_k}")
    occupancy = Occupancy(road_network)
    release = float(rng.uniform(12.0, 25.0))
    front = float(rng.uniform(70.0, 120.0))
    specs: List[VehicleSpec] = []
    for n in range(int(rng.integers(1, 4))):
        spec = place_vehicle(
            rng,
            occupancy,
            f"veh_q{n}",
            route,
            front - 2.5,
            0.0,
            float(rng.uniform(0.8, 1.0)),
            margin=0.5,
            stop_s=front + 0.2,
            stop_window_s=(-1e9, release),
        )
        if spec is None:
            break
        specs.append(replace(spec, s0=front - spec.length / 2.0))
        front = front - spec.length - float(rng.uniform(2.5, 3.5))
    s0 = front - EGO.front_length
    ego_box(occupancy, route, s0)
    others = [road_route(road_network, f"r0:0:f{k}") for k in range(lanes_forward(road_network)) if k != lane_k]
    specs += background_road_traffic(rng, road_network, occupancy, others, float(rng.uniform(0.5, 1.5)), "veh_f")
    specs += background_road_traffic(rng, road_network, occupancy, backward_routes(road_network), 1.0, "veh_o")
    setup = ScenarioSetup(road_network, ExpertIntent(route, 0.9), s0, 0.0, specs)
    return decorate(rng, setup, road_network, route, occupancy)
