"""FlowDriveCore: the recipe end to end, selection, emergency brake, fallbacks with one warning, determinism."""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path
from typing import Any, Callable, FrozenSet, List, Optional

import numpy as np
import pytest
import torch

from flowdrive_planner.features import FlowDriveFeatures, StateNormalizer, build_features
from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.model import save_checkpoint
from flowdrive_planner.planning import (
    CoreConfig,
    FlowDriveCore,
    PdmCandidateScorer,
    Plan,
    PostprocessConfig,
    ScoringOutcome,
)
from flowdrive_planner.planning.candidates import FlowSampler, SamplingConfig, decode_candidates
from flowdrive_planner.planning.stages import CORE_STAGES
from flowdrive_planner.scene import MapView, Scene, StaticObjects, StaticObjectType

from .scenes import LANE_WIDTH, PUBLISHED, ego_history, lead_vehicle_scene, small_net, straight_road, vehicles

T = 40
DT = 0.1
TIMES = np.arange(1, T + 1) * DT
RECIPE_STEPS = {*CORE_STAGES, "total"}  # the stages (tests/planning/test_stages.py pins them) and the whole call


def warnings_of(caplog: pytest.LogCaptureFixture) -> List[logging.LogRecord]:
    return [record for record in caplog.records if record.levelno >= logging.WARNING]


def encode_local(local: np.ndarray) -> torch.Tensor:
    """Normalized samples [1, K, T, 4] whose decoding gives the ego-frame poses ``local`` [K, T, 3]."""
    raw = np.concatenate([local[..., :2], np.cos(local[..., 2:]), np.sin(local[..., 2:])], axis=-1)
    return StateNormalizer().normalize(torch.from_numpy(raw).float())[None]


def fixed_sampler(local: np.ndarray) -> Callable[[Any, Any, Optional[torch.Generator]], torch.Tensor]:
    """A sampler component that returns the given candidates whatever the network says."""
    return lambda net, context, generator: encode_local(local)


def profile(speeds: np.ndarray, lateral: Optional[np.ndarray] = None) -> np.ndarray:
    """Ego-frame poses [T, 3] with segment speeds ``speeds`` [T] along x and lateral positions ``lateral`` [T]."""
    x = np.cumsum(speeds * DT)
    y = np.zeros(T) if lateral is None else lateral
    heading = np.arctan2(np.gradient(y), np.maximum(np.gradient(x), 1e-6))
    return np.stack([x, y, heading], axis=-1)


class NaNNet:
    """A network stub: real encoder, NaN velocities."""

    def __init__(self) -> None:
        self.inner = small_net()
        self.state_normalizer = self.inner.state_normalizer

    def encode(self, features: FlowDriveFeatures) -> Any:
        return self.inner.encode(features)

    def velocity(self, x_t: torch.Tensor, t: torch.Tensor, context: Any) -> torch.Tensor:
        return torch.full_like(x_t, math.nan)


@pytest.fixture(scope="module")
def star_plan() -> Plan:
    core = FlowDriveCore(small_net(), PUBLISHED)
    return core.plan(lead_vehicle_scene(), torch.Generator().manual_seed(0))


def test_flowdrive_star_end_to_end(star_plan: Plan) -> None:
    plan = star_plan
    scene = lead_vehicle_scene()
    assert not plan.fallback and plan.fallback_reason is None
    assert plan.mode == "flowdrive_star"
    assert plan.poses.shape == (T + 1, 3) and np.all(np.isfinite(plan.poses))
    np.testing.assert_allclose(plan.times_s, np.arange(T + 1) * DT)
    np.testing.assert_array_equal(plan.poses[0], scene.ego.pose)
    assert plan.num_candidates == 30 and plan.candidates is not None and plan.candidates.shape == (30, T, 3)
    assert plan.scores is not None and plan.scores.shape == (30,)
    assert np.all((plan.scores >= 0) & (plan.scores <= 1))
    assert plan.metrics is not None and plan.metrics.no_at_fault_collision.shape == (30,)
    assert plan.best_index == int(np.argmax(plan.scores))
    if plan.emergency_brake:
        assert plan.chosen_index is None
    else:
        assert plan.chosen_index == plan.best_index
        expected = local_to_global_poses(plan.candidates[plan.chosen_index], scene.ego.pose)
        np.testing.assert_allclose(plan.poses[1:], expected)
    assert set(plan.timings_ms) >= RECIPE_STEPS and all(value >= 0 for value in plan.timings_ms.values())
    np.testing.assert_allclose(plan.local_poses()[0], 0.0, atol=1e-12)


def test_selection_picks_the_safe_candidate() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=5.0)
    speeds_fast = np.minimum(8.0 + 2.2 * TIMES, 13.0)  # catches the lead vehicle
    speeds_follow = np.maximum(8.0 - 1.0 * TIMES, 5.0)  # settles behind it
    off_road = -LANE_WIDTH / 2 - 8.0 * np.clip(TIMES / 3.0, 0.0, 1.0)  # swerves right, off the road
    local = np.stack([profile(speeds_fast), profile(speeds_follow), profile(speeds_follow, off_road + LANE_WIDTH / 2)])
    core = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local))
    plan = core.plan(scene)
    assert plan.scores is not None and plan.metrics is not None
    assert plan.chosen_index == 1 and plan.best_index == 1 and not plan.emergency_brake
    assert plan.metrics.no_at_fault_collision[0] == 0.0
    assert plan.metrics.drivable_area_compliance[2] == 0.0
    assert plan.scores[1] > max(plan.scores[0], plan.scores[2])
    assert plan.candidates is not None
    np.testing.assert_allclose(plan.poses[1:], local_to_global_poses(plan.candidates[1], scene.ego.pose))
    np.testing.assert_allclose(plan.candidates[1], local[1], atol=0.05)  # feasible: post-processing barely moves it


def test_emergency_brake_replaces_the_plan() -> None:
    scene = Scene(
        ego=ego_history(speed=4.0),
        agents=vehicles([(10.0, -LANE_WIDTH / 2, 0.0)]),
        map=MapView(straight_road()),
        route_roadblock_ids=("rb0", "rb1", "rb2"),
    )
    local = np.stack([profile(np.full(T, 4.0))] * 3)  # all drive into the stopped car within a second
    plan = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local)).plan(scene)
    assert plan.emergency_brake and not plan.fallback and plan.chosen_index is None
    assert plan.chosen_source == "emergency_brake"
    assert plan.metrics is not None and np.all(plan.metrics.no_at_fault_collision == 0)
    travelled = plan.poses[-1, 0] - plan.poses[0, 0]
    assert travelled == pytest.approx(4.0**2 / (2 * 4.0), abs=1e-9)  # stops at 4 m/s^2
    np.testing.assert_allclose(plan.poses[:, 1], -LANE_WIDTH / 2, atol=1e-9)


def test_flowdrive_mode_returns_one_unscored_candidate() -> None:
    plan = FlowDriveCore(small_net(), CoreConfig.published(mode="flowdrive")).plan(
        lead_vehicle_scene(), torch.Generator().manual_seed(0)
    )
    assert plan.num_candidates == 1 and plan.chosen_index == 0 and plan.scores is None and not plan.fallback
    assert "score" not in plan.timings_ms
    scored = FlowDriveCore(small_net(), CoreConfig.published(mode="flowdrive", score_single_candidate=True))
    plan = scored.plan(lead_vehicle_scene(), torch.Generator().manual_seed(0))
    assert plan.scores is not None and plan.scores.shape == (1,)


def test_the_sampler_follows_the_networks_horizon() -> None:
    import dataclasses

    from flowdrive_planner.model import FlowDriveNet

    from .scenes import small_config

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = FlowDriveNet(dataclasses.replace(small_config(), horizon=20)).eval()
    with torch.no_grad():
        context = net.encode(build_features(lead_vehicle_scene()))
        for mode in ("flowdrive", "flowdrive_star"):
            samples = FlowSampler(mode)(net, context, torch.Generator().manual_seed(0))  # type: ignore[arg-type]
            assert samples.shape == (1, 1 if mode == "flowdrive" else 30, 20, 4)


def test_same_seed_same_plan() -> None:
    core = FlowDriveCore(small_net(), CoreConfig.published(sampling=SamplingConfig(num_steps=2)))
    scene = lead_vehicle_scene()
    first = core.plan(scene, torch.Generator().manual_seed(7))
    second = core.plan(scene, torch.Generator().manual_seed(7))
    other = core.plan(scene, torch.Generator().manual_seed(8))
    assert first.candidates is not None and second.candidates is not None and other.candidates is not None
    np.testing.assert_array_equal(first.candidates, second.candidates)
    np.testing.assert_array_equal(first.poses, second.poses)
    assert not np.array_equal(first.candidates, other.candidates)


def check_brake_plan(plan: Plan, scene: Scene) -> None:
    assert plan.chosen_source == "fallback"
    assert plan.fallback and plan.fallback_reason and plan.chosen_index is None
    assert plan.poses.shape == (T + 1, 3) and np.all(np.isfinite(plan.poses))
    np.testing.assert_array_equal(plan.poses[0], scene.ego.pose)
    step = np.linalg.norm(np.diff(plan.poses[:, :2], axis=0), axis=-1) / DT
    assert np.all(np.diff(step) <= 1e-9)  # never speeds up
    assert step[0] <= scene.ego.speed + 1e-9
    assert step[-1] == pytest.approx(0.0, abs=1e-9)  # 8 m/s stops within 4 s at 3 m/s^2


def test_nan_network_gives_a_brake_plan_along_the_lane(caplog: pytest.LogCaptureFixture) -> None:
    scene = lead_vehicle_scene()
    with caplog.at_level(logging.WARNING):
        plan = FlowDriveCore(NaNNet(), PUBLISHED).plan(scene, torch.Generator().manual_seed(0))
    check_brake_plan(plan, scene)
    assert "non-finite" in str(plan.fallback_reason)
    assert len(warnings_of(caplog)) == 1 and "non-finite" in warnings_of(caplog)[0].getMessage()
    np.testing.assert_allclose(plan.poses[:, 1], -LANE_WIDTH / 2, atol=1e-9)  # along the lane centre
    assert plan.poses[-1, 0] == pytest.approx(8.0**2 / (2 * 3.0))
    assert plan.candidates is None and plan.scores is None


def test_empty_map_gives_a_straight_brake_plan(caplog: pytest.LogCaptureFixture) -> None:
    scene = Scene(ego=ego_history(heading=0.3))
    with caplog.at_level(logging.WARNING):
        plan = FlowDriveCore(small_net(), PUBLISHED).plan(scene)
    check_brake_plan(plan, scene)
    assert "empty map" in str(plan.fallback_reason) and len(warnings_of(caplog)) == 1
    np.testing.assert_allclose(plan.poses[:, 2], 0.3)


def test_missing_route_gives_a_brake_plan_along_the_current_lane(caplog: pytest.LogCaptureFixture) -> None:
    scene = Scene(ego=ego_history(), map=MapView(straight_road()), route_roadblock_ids=("elsewhere",))
    with caplog.at_level(logging.WARNING):
        plan = FlowDriveCore(small_net(), PUBLISHED).plan(scene)
    check_brake_plan(plan, scene)
    assert "no route" in str(plan.fallback_reason) and len(warnings_of(caplog)) == 1
    np.testing.assert_allclose(plan.poses[:, 1], -LANE_WIDTH / 2, atol=1e-9)
    allowed = FlowDriveCore(
        small_net(), CoreConfig.published(require_route=False, sampling=SamplingConfig(num_steps=1))
    )
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        plan = allowed.plan(scene, torch.Generator().manual_seed(0))
    assert not plan.fallback and plan.scores is not None and not warnings_of(caplog)


def test_component_exceptions_become_fallbacks(caplog: pytest.LogCaptureFixture) -> None:
    def broken_scorer(
        scene: Scene,
        local_poses: np.ndarray,
        centerline: Optional[np.ndarray],
        previously_collided: FrozenSet[str],
        run_start_s: Optional[float] = None,
    ) -> ScoringOutcome:
        raise RuntimeError("scorer exploded")

    scene = lead_vehicle_scene()
    local = np.stack([profile(np.full(T, 8.0))] * 2)
    with caplog.at_level(logging.WARNING):
        plan = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local), scorer=broken_scorer).plan(scene)
    check_brake_plan(plan, scene)
    assert plan.fallback_reason == "RuntimeError: scorer exploded" and len(warnings_of(caplog)) == 1
    assert plan.candidates is not None and plan.candidates.shape == (2, T, 3)  # kept for rendering
    wrong_shape = FlowDriveCore(
        small_net(), PUBLISHED, sampler=lambda net, context, generator: torch.zeros(1, 3, 10, 4)
    )
    plan = wrong_shape.plan(scene)
    assert plan.fallback and "sampler: expected candidates of shape" in str(plan.fallback_reason)
    with pytest.raises(ValueError, match="scene: expected a Scene"):
        FlowDriveCore(small_net(), PUBLISHED).plan("not a scene")  # type: ignore[arg-type]


def test_speed_limit_of_the_lane_under_ego_reaches_the_postprocessor() -> None:
    seen: List[Optional[float]] = []

    def spy(poses: torch.Tensor, velocity: torch.Tensor, limit: Optional[float]) -> torch.Tensor:
        seen.append(limit)
        return poses

    local = np.stack([profile(np.full(T, 8.0))])
    for limit in (11.0, None):
        scene = Scene(
            ego=ego_history(),
            map=MapView(straight_road(speed_limit_mps=limit)),  # type: ignore[arg-type]
            route_roadblock_ids=("rb0", "rb1", "rb2"),
        )
        FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local), postprocessor=spy).plan(scene)
    assert seen == [11.0, 15.0]
    fast = np.stack([profile(np.full(T, 20.0))])
    scene = lead_vehicle_scene(lead_gap_m=200.0)
    plan = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(fast)).plan(scene)  # lanes limited to 13 m/s
    speeds = np.linalg.norm(np.diff(plan.poses[:, :2], axis=0), axis=-1) / DT
    assert speeds.max() <= 13.0 + 1e-6


def test_collided_obstacles_are_remembered_until_reset() -> None:
    cone = StaticObjects(
        np.array([StaticObjectType.TRAFFIC_CONE]), np.array([[1.0, -LANE_WIDTH / 2, 0.0]]), np.array([[0.5, 0.5]])
    )  # under the ego box now
    scene = Scene(
        ego=ego_history(), static_objects=cone, map=MapView(straight_road()), route_roadblock_ids=("rb0", "rb1", "rb2")
    )
    core = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(np.stack([profile(np.full(T, 8.0))])))
    core.plan(scene)
    assert core.collided == frozenset({"static_0"})
    core.reset()
    assert core.collided == frozenset()


def test_from_checkpoint_matches_the_network(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "net.pt", small_net())
    config = CoreConfig.published(sampling=SamplingConfig(num_steps=2))
    loaded = FlowDriveCore.from_checkpoint(path, config).plan(lead_vehicle_scene(), torch.Generator().manual_seed(1))
    direct = FlowDriveCore(small_net(), config).plan(lead_vehicle_scene(), torch.Generator().manual_seed(1))
    np.testing.assert_array_equal(loaded.poses, direct.poses)
    with pytest.raises(ValueError, match="checkpoint_format"):
        FlowDriveCore.from_checkpoint(path, checkpoint_format="onnx")  # type: ignore[arg-type]


def test_config_round_trip_and_errors() -> None:
    values = {
        "mode": "flowdrive",
        "postprocess": {"smoothing_passes": 2},
        "sampling": {"num_steps": 4, "guidance": {"lateral_offsets_m": [0.0, 3.0]}},
        "scorer": {"mode": "pdm_compat"},
        "tracker": {"q_lateral": [1.0, 10.0, 0.0]},
    }
    config = CoreConfig.from_dict(values)
    assert config.postprocess == PostprocessConfig(smoothing_passes=2)
    assert config.sampling.guidance.num_candidates == 12 and config.scorer.mode == "pdm_compat"
    assert FlowSampler("flowdrive_star", config.sampling).num_candidates == 12
    with pytest.raises(ValueError, match=r"CoreConfig\.mode"):
        CoreConfig(mode="flowdrive++")
    with pytest.raises(ValueError, match="unknown keys"):
        CoreConfig.from_dict({"horizon": 40})
    with pytest.raises(ValueError, match=r"CoreConfig\.dt_s"):
        CoreConfig(dt_s=0.2)
    with pytest.raises(ValueError, match="normalized: expected a tensor of shape"):
        decode_candidates(torch.zeros(3, 2), StateNormalizer())


def shifted(scene: Scene, seconds: float) -> Scene:
    """``scene`` with every ego timestamp ``seconds`` later (the same drive, one planning step on)."""
    ego = scene.ego
    moved = type(ego)(
        time_s=np.asarray(ego.time_s) + seconds,
        rear_axle=ego.rear_axle,
        velocity=ego.velocity,
        acceleration=ego.acceleration,
        vehicle=ego.vehicle,
    )
    return Scene(ego=moved, agents=scene.agents, map=scene.map, route_roadblock_ids=scene.route_roadblock_ids)


def test_the_scorer_gets_the_time_of_the_runs_first_step_until_reset() -> None:
    seen: List[Optional[float]] = []
    inner = PdmCandidateScorer(PUBLISHED.scorer, PUBLISHED.forecast, PUBLISHED.tracker)

    def recording(
        scene: Scene,
        local_poses: np.ndarray,
        centerline: Optional[np.ndarray],
        previously_collided: FrozenSet[str],
        run_start_s: Optional[float] = None,
    ) -> ScoringOutcome:
        seen.append(run_start_s)
        return inner(scene, local_poses, centerline, previously_collided, run_start_s)

    local = np.stack([profile(np.full(T, 8.0))] * 2)
    core = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local), scorer=recording)
    scene = lead_vehicle_scene()
    for seconds in (0.0, 0.1, 0.2):
        core.plan(shifted(scene, seconds))
    core.reset()
    core.plan(shifted(scene, 0.3))
    assert seen == [0.0, 0.0, 0.0, pytest.approx(0.3)]


def test_driven_comfort_reaches_the_plan_metrics_only_when_on() -> None:
    local = np.stack([profile(np.full(T, 8.0))] * 2)
    scene = lead_vehicle_scene()
    off = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(local)).plan(scene)
    on_config = dataclasses.replace(PUBLISHED, scorer=dataclasses.replace(PUBLISHED.scorer, driven_comfort=True))
    on = FlowDriveCore(small_net(), on_config, sampler=fixed_sampler(local)).plan(scene)
    assert off.metrics is not None and off.metrics.driven_comfortable is None
    assert on.metrics is not None and on.metrics.driven_comfortable is not None
    assert on.metrics.driven_comfortable.tolist() == [True, True]  # steady 8 m/s after steady 8 m/s
    with pytest.raises(ValueError, match="driven_comfort: expected horizon_steps >= 15"):
        CoreConfig.from_dict({"horizon_steps": 10, "scorer": {"driven_comfort": True}})
