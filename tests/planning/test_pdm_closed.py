"""PDM-Closed on hand-built scenes: stops behind a stopped lead and for a red light, 15 proposals of 40 steps and
an 80-step plan, the emergency brake, the fallback, determinism."""

from __future__ import annotations

from typing import List, Tuple

import numpy as np
import pytest

from flowdrive_planner.planning.pdm_closed import PdmClosedConfig, PdmClosedCore, PdmClosedPlan
from flowdrive_planner.scene import EgoState, MapView, Scene, TrafficLights, TrafficLightStatus, VehicleParameters
from flowdrive_planner.scoring import simulate
from flowdrive_planner.scoring.forecast import ForecastConfig
from flowdrive_planner.state_index import StateIndex

from .scenes import LANE_WIDTH, ego_history, lead_vehicle_scene, straight_road

VEHICLE = VehicleParameters()
FRONT = VEHICLE.rear_axle_to_center + VEHICLE.length / 2  # [m] rear axle to front bumper
ROUTE = ("rb0", "rb1", "rb2")


def _red_light_scene(status: TrafficLightStatus = TrafficLightStatus.RED, speed: float = 8.0) -> Scene:
    """Ego at x = 0 in lane 0; the route's next roadblock (x from 30 m) is behind a light of ``status``."""
    return Scene(
        ego=ego_history(speed=speed),
        map=MapView(straight_road()),
        traffic_lights=TrafficLights({"l1_0": status}),
        route_roadblock_ids=ROUTE,
    )


def _drive(scene: Scene, steps: int) -> Tuple[np.ndarray, List[PdmClosedPlan]]:
    """Closed loop: each step plan, track the plan for one step (LQR + bicycle); agents and lights stay."""
    core = PdmClosedCore()
    ego = scene.ego
    states = np.zeros((ego.num_frames, 11))
    states[:, :3], states[:, 3:5], states[:, 5:7] = ego.rear_axle, ego.velocity, ego.acceleration
    times = ego.time_s
    plans = []
    for _ in range(steps):
        history = EgoState(times[-21:], states[-21:, :3], states[-21:, 3:5], states[-21:, 5:7], states[-21:, 7])
        now = Scene(history, scene.agents, scene.static_objects, scene.map, scene.traffic_lights, ROUTE)
        plan = core.plan(now)
        plans.append(plan)
        tracked = simulate(plan.poses[None, :16], states[-1], VEHICLE, 0.1)[0, 1]
        states = np.concatenate([states, tracked[None]])
        times = np.append(times, times[-1] + 0.1)
    return states[ego.num_frames - 1 :], plans


def test_fifteen_proposals_of_forty_steps_and_an_eighty_step_plan() -> None:
    plan = PdmClosedCore().plan(lead_vehicle_scene())
    assert plan.fallback_reason is None and not plan.emergency_brake
    assert plan.proposals is not None and plan.proposals.shape == (15, 41, 3)
    assert plan.scores is not None and plan.scores.shape == (15,) and plan.best_index == int(np.argmax(plan.scores))
    assert plan.poses.shape == (81, 3) and np.allclose(plan.times_s, np.arange(81) * 0.1)
    assert np.array_equal(plan.poses[:41], plan.proposals[plan.best_index])  # the best proposal, extended
    assert set(plan.timings_ms) >= {"centerline", "context", "proposals", "track", "score", "select", "total"}


def test_stops_behind_a_stopped_lead_vehicle_with_a_gap() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=30.0, lead_speed=0.0)  # lead rear at 27.6 m
    states, plans = _drive(scene, 70)
    front = states[:, StateIndex.X] + FRONT
    assert not any(plan.fallback for plan in plans)
    assert front.max() < 27.6 - 0.5  # never reached the lead: no collision, a gap of at least 0.5 m
    assert abs(states[-1, StateIndex.VELOCITY_X]) < 0.2 and front[-1] > 27.6 - 6.0  # stopped close behind it
    assert np.all(np.abs(states[:, StateIndex.Y] + LANE_WIDTH / 2) < 0.5)  # in its lane


def test_brakes_for_a_red_light_on_its_route_lane() -> None:
    plan = PdmClosedCore().plan(_red_light_scene())
    assert (plan.poses[:, 0] + FRONT).max() < 30.0  # the plan ends before the red connector (x >= 30 m)
    assert np.linalg.norm(plan.poses[-1, :2] - plan.poses[-2, :2]) < 0.05  # standing at the end
    assert np.all(plan.scores is not None) and plan.fallback_reason is None
    green = PdmClosedCore().plan(_red_light_scene(TrafficLightStatus.GREEN))
    assert (green.poses[:, 0] + FRONT).max() > 40.0  # the light alone made it stop


def test_fast_proposals_stay_on_the_drivable_map() -> None:
    # 20 m/s on 60 m roadblocks: the 4 s proposals reach 80+ m ahead, beyond PDM's 50 m drivable-area radius.
    road = MapView(straight_road(segments=5, speed_limit_mps=22.0))
    scene = Scene(
        ego=ego_history(x=10.0, speed=20.0), map=road, route_roadblock_ids=("rb0", "rb1", "rb2", "rb3", "rb4")
    )
    plan = PdmClosedCore().plan(scene)
    assert plan.metrics is not None and np.all(plan.metrics.drivable_area_compliance[[0, 1, 2, 3, 4, 10, 11, 12]] == 1)
    assert plan.best_index in (4, 14)  # full speed (centre, or +1 m into the free left lane)
    narrow = PdmClosedCore(PdmClosedConfig(forecast=ForecastConfig(num_steps=81))).plan(scene)
    assert narrow.metrics is not None and narrow.metrics.drivable_area_compliance[4] == 0  # cut off the map


def test_emergency_brake_when_every_proposal_collides_soon() -> None:
    scene = lead_vehicle_scene(ego_speed=4.0, lead_gap_m=FRONT + 2.4 + 0.3, lead_speed=0.0)  # 0.3 m to go
    plan = PdmClosedCore().plan(scene)
    assert plan.emergency_brake and plan.metrics is not None
    assert np.all(plan.metrics.no_at_fault_collision == 0.0)
    assert np.allclose(plan.poses[0], scene.ego.pose)  # a brake plan from ego's pose
    steps = np.linalg.norm(np.diff(plan.poses[:, :2], axis=0), axis=-1)
    assert np.all(np.diff(steps) <= 1e-12) and steps[-1] == 0.0  # decelerating to a stop


def test_no_route_gives_a_brake_plan_and_never_raises() -> None:
    scene = Scene(ego=ego_history(), map=MapView(straight_road()), route_roadblock_ids=("elsewhere",))
    plan = PdmClosedCore().plan(scene)
    assert plan.fallback and "route" in str(plan.fallback_reason)
    assert plan.poses.shape == (81, 3) and np.allclose(plan.poses[0], scene.ego.pose)
    with pytest.raises(ValueError, match="expected a Scene"):
        PdmClosedCore().plan("not a scene")  # type: ignore[arg-type]


def test_centreline_once_per_scenario_and_deterministic() -> None:
    core = PdmClosedCore()
    first = core.plan(lead_vehicle_scene())
    path = core.path
    again = core.plan(lead_vehicle_scene(lead_gap_m=20.0))
    assert core.path is path and again.timings_ms["centerline"] < first.timings_ms["centerline"] + 1.0
    core.reset()
    assert core.path is None and core.collided == frozenset()
    fresh = PdmClosedCore().plan(lead_vehicle_scene())
    assert fresh.poses.tobytes() == first.poses.tobytes() and fresh.scores.tobytes() == first.scores.tobytes()


def test_config_checks_the_forecast_horizon_and_step() -> None:
    with pytest.raises(ValueError, match="num_steps"):
        PdmClosedConfig(forecast=ForecastConfig(num_steps=50))
    with pytest.raises(ValueError, match="dt"):
        PdmClosedConfig(forecast=ForecastConfig(num_steps=81, dt=0.2))
    assert PdmClosedConfig().scorer.mode == "pdm_compat"
