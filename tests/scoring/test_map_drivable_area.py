"""``forecast.map_drivable_area``: the map's drivable areas (roadblocks, junctions) count as on-road for the
drivable-area check, and for nothing else; ``scorer.rank_failed``: a choice when every candidate scores 0."""

from __future__ import annotations

import numpy as np
from shapely.geometry import MultiPolygon, box

from flowdrive_planner.scene import MapView, Scene
from flowdrive_planner.scoring import ForecastConfig, ScorerConfig, build_scoring_context, score_candidates
from flowdrive_planner.scoring.metrics import EgoArea
from tests.planning.scenes import ego_history, straight_road
from tests.scoring.scenes import constant_speed, context, road

SHOULDER = box(-30.0, -5.5, 150.0, -3.5)  # map drivable area beside lane 0 (y in [-3.5, 0])
FAR_AWAY = box(500.0, 500.0, 510.0, 510.0)


def scene() -> Scene:
    """One lane along +x (y in [-3.5, 0], roadblocks rb0..rb2), a paved shoulder below it in the map's drivable area;
    ego at 8 m/s on the lane centre."""
    lanes = straight_road(lanes_across=1)
    return Scene(
        ego=ego_history(speed=8.0),
        map=MapView(lanes, drivable_area=(MultiPolygon([SHOULDER, FAR_AWAY]),)),
        route_roadblock_ids=("rb0", "rb1", "rb2"),
    )


def test_a_box_over_the_shoulder_is_on_road_only_with_the_map_areas() -> None:
    states = np.concatenate(
        [
            constant_speed([8.0], y0=-1.75),  # on the lane centre
            constant_speed([8.0], y0=-3.3),  # right corners 1 m over the lane edge, on the shoulder
            constant_speed([8.0], y0=-6.5),  # beyond the shoulder
        ]
    )
    lanes_only, _ = build_scoring_context(scene(), ForecastConfig())
    with_map, _ = build_scoring_context(scene(), ForecastConfig(map_drivable_area=True))
    assert lanes_only.drivable_area.surface == ()
    assert len(with_map.drivable_area.surface) == 1  # the shoulder; the far part of the multi-polygon is dropped
    assert with_map.drivable_area.ids == lanes_only.drivable_area.ids  # lanes, route flags, limits unchanged
    plain = score_candidates(states, lanes_only, ScorerConfig())
    paved = score_candidates(states, with_map, ScorerConfig())
    assert plain.metrics.drivable_area_compliance.tolist() == [1.0, 0.0, 0.0]
    assert paved.metrics.drivable_area_compliance.tolist() == [1.0, 1.0, 0.0]
    for flag in (EgoArea.MULTIPLE_LANES, EgoArea.ONCOMING_TRAFFIC):
        np.testing.assert_array_equal(paved.metrics.ego_areas[..., flag], plain.metrics.ego_areas[..., flag])


def test_when_every_candidate_scores_zero_rank_failed_drives_the_one_on_road_longest() -> None:
    states = constant_speed([20.0, 5.0, 12.0])  # all three leave a road that ends at x = 20 m
    short_road = context(states, drivable=road(x_max=20.0))
    arbitrary = score_candidates(states, short_road, ScorerConfig())
    ranked = score_candidates(states, short_road, ScorerConfig(rank_failed=True))
    assert arbitrary.scores.tolist() == [0.0, 0.0, 0.0] and arbitrary.best_index == 0  # PDM: the first one
    assert ranked.best_index == 1  # the slowest reaches the road's end last
    np.testing.assert_array_equal(ranked.scores, arbitrary.scores)  # the scores themselves are unchanged
    long_road = context(states, drivable=road())
    valid = score_candidates(states, long_road, ScorerConfig())
    assert valid.scores.max() > 0  # a positive best is kept
    assert score_candidates(states, long_road, ScorerConfig(rank_failed=True)).best_index == valid.best_index
