"""Sizes and thresholds of the scene -> feature path (defaults = the official FlowDrive preprocessing)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.validation import check_fields, check_int, check_non_negative, check_positive

__all__ = ["FeatureConfig"]


@dataclass(frozen=True)
class FeatureConfig:
    """Settings of :func:`flowdrive_planner.features.build.build_features`.

    Attributes:
        num_agents: neighbour rows ``Na`` kept, nearest first.
        history_frames: history frames ``H`` per neighbour, current frame included (2 s at 10 Hz = 21).
        num_static: static-object rows ``Ns`` kept, nearest first.
        max_ped_bike: pedestrians + bicycles admitted before vehicles when there are more than ``num_agents``.
        num_lanes: lane rows ``Nl`` kept, nearest first.
        lane_points: points ``P`` per resampled lane polyline (equal arc-length spacing).
        num_route_lanes: route-lane rows ``Nr`` kept.
        map_radius: radius [m] of the lane query around the ego rear axle.
        max_yaw_rate: bound [rad/s] on the ego yaw-rate feature.
        max_steering_angle: bound [rad] on the ego steering-angle feature.
        min_speed_for_yaw_rate: below this |vx| [m/s] the yaw rate and steering angle are set to 0.
        official_is_route: reproduce the official ``lanes_is_route`` (only lanes matching one of the first
            ``num_route_lanes`` stored route lanes are flagged) instead of flagging every on-route lane.
    """

    num_agents: int = 32
    history_frames: int = 21
    num_static: int = 5
    max_ped_bike: int = 10
    num_lanes: int = 70
    lane_points: int = 20
    num_route_lanes: int = 25
    map_radius: float = 100.0
    max_yaw_rate: float = 0.95
    max_steering_angle: float = 2.0 * math.pi / 3.0
    min_speed_for_yaw_rate: float = 0.2
    official_is_route: bool = False

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_int, ("num_agents", "history_frames", "num_lanes"), minimum=1)
        check_fields(self, check_int, ("num_static", "max_ped_bike", "num_route_lanes"), minimum=0)
        check_int("FeatureConfig.lane_points", self.lane_points, minimum=2)
        check_fields(self, check_positive, ("map_radius", "max_yaw_rate", "max_steering_angle"))
        check_non_negative("FeatureConfig.min_speed_for_yaw_rate", self.min_speed_for_yaw_rate)
