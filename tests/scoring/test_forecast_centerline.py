"""Scene -> scoring context: forecasts, map conversion and the route centreline, on a small hand-built map."""

from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import pytest

from flowdrive_planner.scene import (
    AgentTracks,
    AgentType,
    EgoState,
    Lane,
    MapView,
    Scene,
    StaticObjects,
    StaticObjectType,
    TrafficLights,
    TrafficLightStatus,
)
from flowdrive_planner.scoring import ScorerConfig, score_candidates
from flowdrive_planner.scoring.centerline import route_centerline, starting_lane
from flowdrive_planner.scoring.forecast import ForecastConfig, build_scoring_context, forecast_obstacles

from .scenes import constant_speed


def straight_lane(
    lane_id: str,
    start: Tuple[float, float],
    end: Tuple[float, float],
    roadblock: str,
    successors: Sequence[str] = (),
    connector: bool = False,
) -> Lane:
    start_point, end_point = np.asarray(start, float), np.asarray(end, float)
    direction = (end_point - start_point) / np.linalg.norm(end_point - start_point)
    left = np.array([-direction[1], direction[0]]) * 1.75
    centre = np.linspace(start_point, end_point, 11)
    return Lane(
        lane_id,
        centre,
        centre + left,
        centre - left,
        roadblock,
        speed_limit_mps=12.0,
        successors=tuple(successors),
        is_connector=connector,
    )


def road_map(extra: Sequence[Lane] = ()) -> MapView:
    """A -> B (connector) -> C along y = -1.75; B also leads to D (off route); L is the oncoming lane."""
    return MapView(
        lanes=(
            *extra,
            straight_lane("A", (-50, -1.75), (0, -1.75), "rA", ["B"]),
            straight_lane("B", (0, -1.75), (50, -1.75), "rB", ["C", "D"], connector=True),
            straight_lane("C", (50, -1.75), (100, -1.75), "rC"),
            straight_lane("D", (50, -1.75), (80, -30), "rD"),
            straight_lane("L", (100, 1.75), (-50, 1.75), "rL"),
        )
    )


def agents(entries: Dict[str, Tuple[AgentType, Tuple[float, float, float], Tuple[float, float]]]) -> AgentTracks:
    """One-frame tracks: id -> (type, centre pose, global velocity)."""
    count = len(entries)
    sizes = [(2.0, 4.8) if kind == AgentType.VEHICLE else (0.6, 0.6) for kind, _, _ in entries.values()]
    return AgentTracks(
        track_ids=tuple(entries),
        types=np.array([int(kind) for kind, _, _ in entries.values()]),
        poses=np.array([[pose] for _, pose, _ in entries.values()]),
        velocities=np.array([[velocity] for _, _, velocity in entries.values()]),
        sizes=np.array(sizes)[:, None],
        valid=np.ones((count, 1), bool),
    )


def scene(
    tracks: Optional[AgentTracks] = None,
    route: Sequence[str] = ("rA", "rB", "rC"),
    lights: Optional[Dict[str, TrafficLightStatus]] = None,
    ego_xy: Tuple[float, float] = (-10.0, -1.75),
    speed: float = 10.0,
    heading: float = 0.0,
    extra_lanes: Sequence[Lane] = (),
) -> Scene:
    statics = StaticObjects(
        np.array([int(StaticObjectType.TRAFFIC_CONE)]), np.array([[10.0, -3.0, 0.0]]), np.array([[0.4, 0.4]])
    )
    return Scene(
        ego=EgoState.from_current(np.array([*ego_xy, heading]), velocity=np.array([speed, 0.0])),
        agents=tracks if tracks is not None else AgentTracks.empty(1),
        static_objects=statics,
        map=road_map(extra_lanes),
        traffic_lights=TrafficLights(lights or {}),
        route_roadblock_ids=tuple(route),
    )


def test_centerline_follows_the_route() -> None:
    line = route_centerline(scene())
    assert line is not None and line.lane_ids == ("A", "B", "C") and line.reached_goal
    assert line.length == pytest.approx(150.0)
    np.testing.assert_allclose(line.project(np.array([[-10.0, -1.0], [60.0, -1.75]])), [40.0, 110.0], atol=1e-9)


def test_centerline_without_reachable_goal_takes_the_deepest_path() -> None:
    line = route_centerline(scene(route=("rA", "rB", "rX")))
    assert line is not None and line.lane_ids == ("A", "B") and not line.reached_goal
    assert route_centerline(scene(route=())) is None


def test_starting_lane_prefers_the_aligned_lane() -> None:
    # R covers A in the opposite direction; both are on the route and contain the rear axle.
    reverse = straight_lane("R", (0, -1.75), (-50, -1.75), "rR")
    route = ("rA", "rB", "rC", "rR")
    assert starting_lane(scene(route=route, extra_lanes=[reverse])) == "A"
    assert starting_lane(scene(route=route, extra_lanes=[reverse], heading=np.pi)) == "R"
    assert starting_lane(scene(ego_xy=(-10.0, 30.0))) == "A"  # no route lane contains ego: the nearest one


def test_forecast_velocity_hold_and_filters() -> None:
    tracks = agents(
        {
            "fast": (AgentType.VEHICLE, (20.0, -1.75, 0.3), (10.0, 0.0)),  # heading misaligned with motion
            "slow": (AgentType.VEHICLE, (-20.0, -1.75, 0.0), (-0.3, 0.2)),  # backwards, below 0.5 m/s
            "far": (AgentType.VEHICLE, (80.0, 0.0, 0.0), (5.0, 0.0)),  # beyond 50 m of the ego centre
            "walker": (AgentType.PEDESTRIAN, (5.0, -4.0, 0.0), (0.0, 0.0)),
        }
    )
    forecast = forecast_obstacles(scene(tracks))
    assert set(forecast.tokens) == {"fast", "slow", "walker", "static_0"}
    corners = {token: forecast.corners[:, i] for i, token in enumerate(forecast.tokens)}
    np.testing.assert_allclose(corners["fast"][1], corners["fast"][0])  # held
    np.testing.assert_allclose(corners["fast"][2] - corners["fast"][0], [[2.0, 0.0]] * 4, atol=1e-12)
    np.testing.assert_allclose(corners["fast"][3], corners["fast"][2])
    speed = np.hypot(0.3, 0.2)
    np.testing.assert_allclose(corners["slow"][4] - corners["slow"][0], [[-0.4 * speed, 0.0]] * 4, atol=1e-12)
    flags = {token: (bool(a), bool(s)) for token, a, s in zip(forecast.tokens, forecast.is_agent, forecast.is_stopped)}
    assert flags == {"fast": (True, False), "slow": (True, False), "walker": (True, True), "static_0": (False, True)}
    assert forecast.types[forecast.tokens.index("static_0")] == "TRAFFIC_CONE"
    nearest = forecast_obstacles(scene(tracks), ForecastConfig(max_vehicles=1))
    assert [token for token in nearest.tokens if token in ("fast", "slow")] == ["slow"]


def test_context_map_route_lights_and_collided() -> None:
    tracks = agents({"touching": (AgentType.VEHICLE, (-7.0, -1.0, 0.0), (10.0, 0.0))})
    lights = {"B": TrafficLightStatus.RED, "D": TrafficLightStatus.RED, "C": TrafficLightStatus.GREEN}
    context, collided = build_scoring_context(scene(tracks, lights=lights), previously_collided=frozenset({"old"}))
    assert collided == {"old", "touching"} and context.collided_tokens == collided
    on_route = dict(zip(context.drivable_area.ids, context.drivable_area.on_route))
    assert on_route == {"A": True, "B": True, "L": False}  # C and D lie beyond 50 m of the ego centre
    assert context.red_lights.lane_ids == ("B",)
    assert len(context.intersections) == 1  # the connector B
    np.testing.assert_allclose(context.centerline[[0, -1]], [[-50.0, -1.75], [100.0, -1.75]])
    np.testing.assert_allclose(context.drivable_area.limits_mps, 12.0)


def test_drivable_radius_widens_the_map_but_not_the_obstacles() -> None:
    tracks = agents({"far": (AgentType.VEHICLE, (60.0, -1.75, 0.0), (0.0, 0.0))})  # 68.5 m from the ego centre
    wide, _ = build_scoring_context(scene(tracks), ForecastConfig(drivable_radius_m=80.0))
    assert set(wide.drivable_area.ids) == {"A", "B", "C", "D", "L"} and "far" not in wide.obstacles.tokens
    default, _ = build_scoring_context(scene(tracks), ForecastConfig(drivable_radius_m=None))
    assert set(default.drivable_area.ids) == {"A", "B", "L"}  # the map radius (50 m) by default
    with pytest.raises(ValueError, match="drivable_radius_m"):
        ForecastConfig(drivable_radius_m=0.0)


def test_scene_context_scores_as_expected() -> None:
    # The stopped pedestrian on the ego lane 15 m ahead is hit at 10 m/s, not when stopping; the red connector B
    # starts 10 m ahead, so driving on fails the red-light term.
    tracks = agents({"walker": (AgentType.PEDESTRIAN, (5.0, -1.75, 0.0), (0.0, 0.0))})
    context, _ = build_scoring_context(scene(tracks, lights={"B": TrafficLightStatus.RED}))
    states = constant_speed([10.0, 0.0], x0=-10.0)
    states[1, 0] = states[0, 0]
    result = score_candidates(states, context, ScorerConfig())
    assert result.metrics.no_at_fault_collision.tolist() == [0.0, 1.0]
    assert result.metrics.red_light_compliance.tolist() == [0.0, 1.0]
    assert result.best_index == 1
