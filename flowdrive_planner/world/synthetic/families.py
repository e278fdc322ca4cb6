"""Scenario families: one setup function per nuPlan-style scenario type, each drawing a road layout, the ego's
route and behaviour, and the traffic that makes the type what it is (a lead, a queue, a red light, a crossing
pedestrian, a parked car...). Every function takes a numpy Generator and the
:class:`~flowdrive_planner.world.synthetic.map_styles.MapStyle` its roads and junctions are drawn from, and returns
a :class:`~flowdrive_planner.world.synthetic.world.ScenarioSetup` at the first logged frame (-2 s).
"""

from __future__ import annotations

from typing import Callable, Dict

import numpy as np

from flowdrive_planner.world.synthetic.families_junction import (
    starting_left_turn,
    starting_right_turn,
    starting_straight_traffic_light_intersection_traversal,
    stationary_in_traffic,
)
from flowdrive_planner.world.synthetic.families_road import (
    changing_lane,
    following_lane_with_lead,
    following_lane_without_lead,
    high_magnitude_speed,
    low_magnitude_speed,
    near_multiple_vehicles,
    nudging_around_parked_vehicle,
    overtaking_slow_lead,
    stopping_with_lead,
    traversing_pickup_dropoff,
    waiting_for_pedestrian_to_cross,
)
from flowdrive_planner.world.synthetic.map_styles import MapStyle
from flowdrive_planner.world.synthetic.world import ScenarioSetup

__all__ = ["FAMILIES"]

FAMILIES: Dict[str, Callable[[np.random.Generator, MapStyle], ScenarioSetup]] = {
    "stationary_in_traffic": stationary_in_traffic,
    "following_lane_with_lead": following_lane_with_lead,
    "following_lane_without_lead": following_lane_without_lead,
    "near_multiple_vehicles": near_multiple_vehicles,
    "high_magnitude_speed": high_magnitude_speed,
    "low_magnitude_speed": low_magnitude_speed,
    "stopping_with_lead": stopping_with_lead,
    "changing_lane": changing_lane,
    "starting_straight_traffic_light_intersection_traversal": starting_straight_traffic_light_intersection_traversal,
    "starting_right_turn": starting_right_turn,
    "starting_left_turn": starting_left_turn,
    "traversing_pickup_dropoff": traversing_pickup_dropoff,
    "waiting_for_pedestrian_to_cross": waiting_for_pedestrian_to_cross,
    "nudging_around_parked_vehicle": nudging_around_parked_vehicle,
    "overtaking_slow_lead": overtaking_slow_lead,
}
