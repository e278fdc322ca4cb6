"""The drivable area the scorer sees must reach as far as a fast plan: lanes beyond ``forecast.drivable_radius_m``
of ego count as off-road, so at 23 m/s (a 4 s plan of 92 m) a 50 m radius marks an in-lane plan as leaving the road."""

from __future__ import annotations

import numpy as np

from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.scene import MapView, Scene
from flowdrive_planner.scoring import ForecastConfig

from .scenes import ego_history, small_net, straight_road
from .test_core import fixed_sampler, profile


def _fast_scene() -> Scene:
    """Ego at 23 m/s in lane 0 of a straight road cut into 60 m roadblocks from x = -30 m (limit 25 m/s)."""
    return Scene(
        ego=ego_history(speed=23.0),
        map=MapView(straight_road(speed_limit_mps=25.0)),
        route_roadblock_ids=("rb0", "rb1", "rb2"),
    )


def test_an_in_lane_plan_beyond_the_drivable_radius_scores_as_off_road() -> None:
    sampler = fixed_sampler(profile(np.full(40, 23.0))[None])  # 92 m straight ahead, in lane 0 (roadblock rb2)
    near = FlowDriveCore(small_net(), CoreConfig(forecast=ForecastConfig(drivable_radius_m=50.0)), sampler=sampler)
    far = FlowDriveCore(small_net(), CoreConfig(forecast=ForecastConfig(drivable_radius_m=120.0)), sampler=sampler)
    blind, seen = near.plan(_fast_scene()), far.plan(_fast_scene())
    assert blind.metrics is not None and seen.metrics is not None and seen.scores is not None
    assert blind.metrics.drivable_area_compliance[0] == 0.0  # rb2 starts 90 m ahead: outside 50 m, "off-road"
    assert seen.metrics.drivable_area_compliance[0] == 1.0 and seen.scores[0] > 0.9
