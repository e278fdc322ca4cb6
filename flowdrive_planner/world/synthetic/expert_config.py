"""Settings, intent and output of the rule-based expert (:mod:`flowdrive_planner.world.synthetic.expert`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from flowdrive_planner.world.synthetic.agents import IDMParameters

__all__ = ["ExpertConfig", "ExpertIntent", "ExpertPlan"]


@dataclass(frozen=True)
class ExpertConfig:
    """Tuning of the expert (SI units)."""

    idm: IDMParameters = field(default_factory=lambda: IDMParameters(1.3, 2.0, 7.0, 1.5, 2.5, 4.0))
    lateral_accel: float = 1.8  # curve speed bound [m/s^2]
    jerk_up: float = 2.0  # max rate of acceleration increase [m/s^3]
    jerk_down: float = 3.5  # max rate of acceleration decrease unless braking is urgent [m/s^3]
    lateral_time_s: float = 3.5  # time to converge laterally (lane change duration) [s]
    min_lateral_m: float = 15.0  # shortest lateral convergence distance [m]
    nudge_margin_m: float = 0.45  # lateral clearance kept to a nudged obstacle [m]
    max_nudge_m: float = 1.6  # largest nudge offset [m]
    corridor_margin_m: float = 0.3  # extra half width of the driving corridor [m]
    pedestrian_margin_m: float = 0.6  # extra half width for pedestrian forecasts [m]
    pedestrian_horizon_s: float = 4.0  # forecast horizon for pedestrians [s]
    crosswalk_buffer_m: float = 1.5  # pedestrians this close to a crosswalk are on it [m]
    yellow_decel: float = 3.0  # stop at yellow when it needs less than this [m/s^2]
    brake_start: float = 1.0  # a stop target is braked for once stopping needs this deceleration [m/s^2]
    standstill_gap_m: float = 2.0  # gap kept to a standing obstacle [m]
    lookahead_m: float = 110.0  # obstacle search distance [m]
    overtake_ratio: float = 0.7  # overtake leads slower than this fraction of the desired speed
    replan_lateral_m: float = 0.6  # continue the previous lateral plan while the offset error is below [m]
    replan_slope: float = 0.15  # ... and the heading error below [rad]
    dt: float = 0.1  # plan step [s]


@dataclass(frozen=True)
class ExpertIntent:
    """What the expert wants in a scenario.

    Attributes:
        lane_ids: route as a lane sequence (start lane first).
        speed_factor: desired speed as a fraction of the allowed speed.
        lane_change: (earliest scenario time [s], "left" | "right") of a planned lane change, or None.
        overtake: overtake slow leads on a same-direction lane when possible.
        nudge: pass obstacles that intrude partly into the lane with a lateral offset.
    """

    lane_ids: Tuple[str, ...]
    speed_factor: float = 1.0
    lane_change: Optional[Tuple[float, str]] = None
    overtake: bool = False
    nudge: bool = True


@dataclass(frozen=True, eq=False)
class ExpertPlan:
    """A plan of ``H + 1`` states at ``dt`` (index 0 = now): ``time_s`` [s], ``poses`` ``[H+1, 3]`` global rear
    axle, ``speed`` [m/s], ``accel`` [m/s^2], ``curvature`` [1/m] of the driven line."""

    time_s: np.ndarray
    poses: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    curvature: np.ndarray
