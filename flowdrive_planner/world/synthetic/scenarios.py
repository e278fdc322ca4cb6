"""Scenario types, their long-tailed frequencies, and seeded generation of labelled scenarios.

``generate_scenario(seed)`` draws the type from :data:`SCENARIO_WEIGHTS` with one random stream and builds the
scenario with another (both derived from the seed), so ``generate_scenario(seed)`` equals
``generate_scenario(seed, its_type)`` and the same seed always gives a byte-identical scenario. A generated log
is checked (no ego collision, ego inside the drivable area); a failed attempt is redrawn with a derived stream.

The roads and junctions come from a map style (:mod:`~flowdrive_planner.world.synthetic.map_styles`, ``standard``
unless given); the same seed and type in another style is another scenario, with its own token
``syn_{style}_{seed:010d}`` (``standard`` keeps ``syn_{seed:010d}``).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import shapely

from flowdrive_planner.boxes import box_corners, boxes_overlap
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.families import FAMILIES
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE, MapStyle, resolve_map_style
from flowdrive_planner.world.synthetic.scenario import Scenario
from flowdrive_planner.world.synthetic.world import rollout

__all__ = [
    "SCENARIO_TYPES",
    "SCENARIO_WEIGHTS",
    "check_scenario",
    "generate_scenario",
    "sample_scenario_type",
    "synthetic_token",
    "type_histogram",
]

LOGGER = logging.getLogger(__name__)

# Relative frequencies (most common / rarest = 27.5).
SCENARIO_WEIGHTS: Dict[str, float] = {
    "stationary_in_traffic": 22.0,
    "following_lane_with_lead": 20.0,
    "following_lane_without_lead": 14.0,
    "near_multiple_vehicles": 9.0,
    "high_magnitude_speed": 7.0,
    "low_magnitude_speed": 6.0,
    "stopping_with_lead": 5.0,
    "changing_lane": 4.0,
    "starting_straight_traffic_light_intersection_traversal": 3.5,
    "starting_right_turn": 3.0,
    "starting_left_turn": 2.5,
    "traversing_pickup_dropoff": 2.0,
    "waiting_for_pedestrian_to_cross": 1.5,
    "nudging_around_parked_vehicle": 1.2,
    "overtaking_slow_lead": 0.8,
}
SCENARIO_TYPES: Tuple[str, ...] = tuple(SCENARIO_WEIGHTS)
MAX_ATTEMPTS = 6


def sample_scenario_type(seed: int) -> str:
    """The type drawn for ``seed`` (its own random stream, independent of the world stream)."""
    rng = np.random.default_rng([int(seed), 0])
    weights = np.array(list(SCENARIO_WEIGHTS.values()))
    return SCENARIO_TYPES[int(rng.choice(len(SCENARIO_TYPES), p=weights / weights.sum()))]


def type_histogram(seeds: Sequence[int]) -> Dict[str, int]:
    """Count of each type over ``seeds`` (every type listed, most common first)."""
    counts = {name: 0 for name in SCENARIO_TYPES}
    for seed in seeds:
        counts[sample_scenario_type(seed)] += 1
    return dict(sorted(counts.items(), key=lambda item: -item[1]))


def _travel(scenario: Scenario) -> float:
    start = scenario.start_index
    return float(np.sum(np.linalg.norm(np.diff(scenario.ego[start:, :2], axis=0), axis=-1)))


def _min_speed(scenario: Scenario) -> float:
    return float(scenario.ego[scenario.start_index :, StateIndex.VELOCITY_X].min())


# What a scenario of each type must show (else it is redrawn): name -> (test, description).
TYPE_CHECKS: Dict[str, Tuple[Callable[[Scenario], bool], str]] = {
    "stationary_in_traffic": (lambda s: _travel(s) < 10.0, "ego nearly stationary"),
    "stopping_with_lead": (lambda s: _min_speed(s) < 0.3, "ego stops"),
    "waiting_for_pedestrian_to_cross": (lambda s: _min_speed(s) < 1.0, "ego waits"),
    "starting_left_turn": (lambda s: _travel(s) > 15.0, "ego starts and turns"),
    "starting_right_turn": (lambda s: _travel(s) > 15.0, "ego starts and turns"),
    "starting_straight_traffic_light_intersection_traversal": (lambda s: _travel(s) > 30.0, "ego traverses"),
}


def check_scenario(scenario: Scenario) -> Optional[str]:
    """None when the expert log is clean and shows its type, else the reason: an ego box overlapping an agent or
    static object, an ego corner off the drivable area, or the type's defining behaviour missing."""
    ego = scenario.ego
    vehicle = scenario.vehicle
    heading = ego[:, StateIndex.HEADING]
    center = ego[:, :2] + vehicle.rear_axle_to_center * np.stack([np.cos(heading), np.sin(heading)], -1)
    ego_box = box_corners(center, heading, np.array([vehicle.width, vehicle.length]))  # [T, 4, 2]
    agents = scenario.agents
    if len(agents):
        boxes = box_corners(agents.poses[..., :2], agents.poses[..., 2], agents.sizes)  # [Na, T, 4, 2]
        hit = boxes_overlap(ego_box[None], boxes) & agents.valid
        if np.any(hit):
            row, frame = np.argwhere(hit)[0]
            return f"ego overlaps agent {agents.track_ids[row]} at t={scenario.time_s[frame]:.1f} s"
    statics = scenario.static_objects
    if len(statics):
        boxes = box_corners(statics.poses[:, :2], statics.poses[:, 2], statics.sizes)
        hit = boxes_overlap(ego_box[:, None], boxes[None])
        if np.any(hit):
            return f"ego overlaps static object at t={scenario.time_s[np.argwhere(hit)[0][0]]:.1f} s"
    union = scenario.road_network.drivable_union()
    corners = ego_box.reshape(-1, 2)
    distance = shapely.distance(union, shapely.points(corners))
    if np.any(distance > 0.3):
        frame = int(np.argmax(distance > 0.3)) // 4
        return f"ego leaves the drivable area at t={scenario.time_s[frame]:.1f} s"
    check = TYPE_CHECKS.get(scenario.scenario_type)
    if check is not None and not check[0](scenario):
        return f"{scenario.scenario_type}: expected '{check[1]}'"
    return None


def synthetic_token(seed: int, map_style: Union[str, MapStyle] = DEFAULT_MAP_STYLE) -> str:
    """The token of the scenario of ``seed`` in ``map_style``: ``syn_{seed:010d}`` in the standard style,
    ``syn_{style}_{seed:010d}`` in any other."""
    name = resolve_map_style(map_style).name
    return f"syn_{int(seed):010d}" if name == DEFAULT_MAP_STYLE else f"syn_{name}_{int(seed):010d}"


def generate_scenario(
    seed: int, scenario_type: Optional[str] = None, map_style: Union[str, MapStyle] = DEFAULT_MAP_STYLE
) -> Scenario:
    """The scenario of ``seed`` (type drawn from the frequencies unless given) with roads and junctions of
    ``map_style`` (a registered name or a :class:`MapStyle`); deterministic.

    Raises:
        ValueError: an unknown scenario type or map style.
    """
    seed = int(seed)
    style = resolve_map_style(map_style)
    name = sample_scenario_type(seed) if scenario_type is None else scenario_type
    if name not in FAMILIES:
        raise ValueError(f"generate_scenario.scenario_type: expected one of {list(FAMILIES)}, got {name!r}")
    token = synthetic_token(seed, style)
    failures: List[str] = []
    scenario: Optional[Scenario] = None
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, 1, attempt])
        try:
            setup = FAMILIES[name](rng, style)
        except (ValueError, IndexError) as error:  # a layout without the needed lanes: redraw
            failures.append(f"setup: {error}")
            continue
        scenario = rollout(setup, token, name, seed)
        if style.name != DEFAULT_MAP_STYLE:
            scenario = replace(scenario, map_style=style.name)
        problem = check_scenario(scenario)
        if problem is None:
            return scenario
        failures.append(problem)
    LOGGER.warning(
        "scenario seed %d (%s, %s map style): no clean attempt in %d (%s)",
        seed,
        name,
        style.name,
        MAX_ATTEMPTS,
        "; ".join(failures),
    )
    if scenario is None:
        raise RuntimeError(f"generate_scenario: seed {seed} ({name}, {style.name}) could not be set up: {failures}")
    return scenario
