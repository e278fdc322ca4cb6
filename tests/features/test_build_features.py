"""build_features as a whole: shapes/dtypes, padding, empty scenes, SE2 invariance, normalizer round trip, config."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flowdrive_planner.features import (
    LANE_KEYS,
    NEIGHBOR_KEYS,
    STATIC_KEYS,
    FeatureConfig,
    FeatureNormalizer,
    FlowDriveFeatures,
    build_features,
    lane_arrays,
    neighbor_arrays,
    static_arrays,
)
from flowdrive_planner.scene import MapView, Scene, StaticObjects

SHAPES = {
    "ego_current_state": ((10,), torch.float32),
    "neighbor_agents_past": ((32, 21, 11), torch.float32),
    "static_objects": ((5, 10), torch.float32),
    "lanes": ((70, 20, 12), torch.float32),
    "lanes_speed_limit": ((70, 1), torch.float32),
    "lanes_has_speed_limit": ((70, 1), torch.bool),
    "lanes_is_route": ((70, 1), torch.int64),
    "route_lanes": ((25, 20, 12), torch.float32),
    "route_lanes_speed_limit": ((25, 1), torch.float32),
    "route_lanes_has_speed_limit": ((25, 1), torch.bool),
}


def _assert_layout(features: FlowDriveFeatures) -> None:
    assert not features.is_batched
    for name, (shape, dtype) in SHAPES.items():
        value = getattr(features, name)
        assert tuple(value.shape) == shape and value.dtype == dtype, name


def test_empty_scene_gives_all_padding(kit: SimpleNamespace) -> None:
    features = build_features(Scene(kit.ego_at((500.0, -20.0, 2.0), velocity=(3.0, 0.0))))
    _assert_layout(features)
    np.testing.assert_array_equal(features.ego_current_state.numpy(), [0, 0, 1, 0, 3, 0, 0, 0, 0, 0])
    for name in SHAPES:
        if name != "ego_current_state":
            assert torch.count_nonzero(getattr(features, name)) == 0, name


def test_lanes_out_of_range_and_agents_absent_now_give_padding(kit: SimpleNamespace) -> None:
    far = kit.straight_lane("far", (300.0, 0.0), (350.0, 0.0))
    valid = np.array([[True, False]])
    tracks = kit.agents([(5.0, 0.0, 0.0)], num_frames=2, valid=valid)
    features = build_features(
        Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks, map=MapView((far,)), route_roadblock_ids=("rb",))
    )
    for name in SHAPES:
        if name != "ego_current_state":
            assert torch.count_nonzero(getattr(features, name)) == 0, name


def _rows_nonzero(tensor: torch.Tensor) -> np.ndarray:
    flat = tensor.reshape(tensor.shape[0], -1)
    return (flat != 0).any(dim=1).numpy()


def test_padding_rows_exactly_zero(kit: SimpleNamespace) -> None:
    lanes = (kit.straight_lane("l0", (0.0, 0.0), (30.0, 0.0), "rb0"), kit.straight_lane("l1", (0.0, 4.0), (30.0, 4.0)))
    tracks = kit.agents([(5.0, 3.0, 0.0), (-7.0, 0.0, 1.0), (0.0, 9.0, 2.0)], num_frames=21)
    statics = StaticObjects(np.array([1]), np.array([[3.0, -3.0, 0.0]]), np.full((1, 2), 0.5))
    scene = Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks, statics, MapView(lanes), route_roadblock_ids=("rb0",))
    features = build_features(scene)
    expected = {"neighbor_agents_past": 3, "static_objects": 1, "lanes": 2, "route_lanes": 1}
    for name, filled in expected.items():
        rows = _rows_nonzero(getattr(features, name))
        np.testing.assert_array_equal(rows, np.arange(rows.shape[0]) < filled, err_msg=name)
    assert (features.lanes[:2] != 0).any(dim=-1).all()  # every point of a real lane carries its light one-hot
    assert (features.neighbor_agents_past[:3] != 0).any(dim=-1).all()


def _assert_features_close(first: FlowDriveFeatures, second: FlowDriveFeatures, atol: float) -> None:
    for name, value in first.as_dict().items():
        other = getattr(second, name)
        if value.dtype.is_floating_point:
            np.testing.assert_allclose(value.numpy(), other.numpy(), atol=atol, rtol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(value.numpy(), other.numpy(), err_msg=name)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**16),
    x=st.floats(-5000.0, 5000.0),
    y=st.floats(-5000.0, 5000.0),
    rotation=st.floats(-np.pi, np.pi),
)
def test_features_invariant_under_a_rigid_motion_of_the_world(
    kit: SimpleNamespace, seed: int, x: float, y: float, rotation: float
) -> None:
    config = FeatureConfig(num_lanes=20, num_route_lanes=6)  # 27 lanes in range: ranking and cuts are exercised
    reference = build_features(kit.random_world(seed), config)
    moved = build_features(kit.random_world(seed, (x, y, rotation)), config)
    assert torch.count_nonzero(reference.neighbor_agents_past[:, -1, 0]) > 30
    _assert_features_close(reference, moved, atol=1e-5)


def test_random_world_is_non_trivial(kit: SimpleNamespace) -> None:
    # The invariance test relies on the world being non-trivial: some route lanes, turning ego, cut lanes.
    features = build_features(kit.random_world(3), FeatureConfig(num_lanes=20))
    assert int(features.lanes_is_route.sum()) > 0
    assert features.ego_current_state[9] != 0
    assert bool((features.lanes.reshape(20, -1) != 0).any(dim=1).all())


def test_normalizer_round_trip_on_built_features(kit: SimpleNamespace) -> None:
    raw = build_features(kit.random_world(7))
    normalizer = FeatureNormalizer()
    normalized = normalizer.normalize(raw)
    _assert_layout(normalized)
    back = normalizer.denormalize(normalized)
    _assert_features_close(raw, back, atol=1e-4)
    padding = (raw.lanes == 0).all(dim=-1)
    assert padding.any() and bool((normalized.lanes[padding] == 0).all())
    agents = raw.neighbor_agents_past[:, -1]
    np.testing.assert_allclose(
        normalized.neighbor_agents_past[:, -1, 0][agents[:, 0] != 0].numpy(),
        ((agents[:, 0][agents[:, 0] != 0] - 10.0) / 20.0).numpy(),
        rtol=1e-6,
    )


def test_batched_collate_of_built_features(kit: SimpleNamespace) -> None:
    batch = FlowDriveFeatures.collate([build_features(kit.random_world(1)), build_features(kit.random_world(2))])
    assert batch.batch_size == 2 and tuple(batch.lanes.shape) == (2, 70, 20, 12)


def test_custom_sizes(kit: SimpleNamespace) -> None:
    config = FeatureConfig(num_agents=4, history_frames=5, num_static=2, num_lanes=3, lane_points=7, num_route_lanes=1)
    features = build_features(kit.random_world(5), config)
    assert tuple(features.neighbor_agents_past.shape) == (4, 5, 11)
    assert tuple(features.static_objects.shape) == (2, 10)
    assert tuple(features.lanes.shape) == (3, 7, 12) and tuple(features.route_lanes.shape) == (1, 7, 12)


def test_the_three_key_groups_partition_the_features_and_build_them(kit: SimpleNamespace) -> None:
    assert sorted(NEIGHBOR_KEYS + STATIC_KEYS + LANE_KEYS) == sorted(SHAPES)
    config = FeatureConfig(num_lanes=20, num_route_lanes=6)
    scene = kit.random_world(4)
    features = build_features(scene, config)
    for group, keys in ((neighbor_arrays, NEIGHBOR_KEYS), (static_arrays, STATIC_KEYS), (lane_arrays, LANE_KEYS)):
        arrays = group(scene, config)
        assert tuple(arrays) == keys
        for name, value in arrays.items():
            assert isinstance(value, np.ndarray)
            torch.testing.assert_close(torch.from_numpy(value), getattr(features, name), rtol=0, atol=0)


def test_bad_arguments_name_the_field(kit: SimpleNamespace) -> None:
    with pytest.raises(ValueError, match="scene"):
        build_features("not a scene")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="config"):
        build_features(Scene(kit.ego_at((0.0, 0.0, 0.0))), {"num_agents": 3})  # type: ignore[arg-type]
    for group in (neighbor_arrays, static_arrays, lane_arrays):
        with pytest.raises(ValueError, match=f"{group.__name__}: scene: expected a Scene"):
            group("not a scene")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"num_agents": 0}, "num_agents"),
        ({"history_frames": 2.5}, "history_frames"),
        ({"lane_points": 1}, "lane_points"),
        ({"num_lanes": True}, "num_lanes"),
        ({"max_ped_bike": -1}, "max_ped_bike"),
        ({"map_radius": 0.0}, "map_radius"),
        ({"map_radius": float("nan")}, "map_radius"),
        ({"max_yaw_rate": -1.0}, "max_yaw_rate"),
        ({"min_speed_for_yaw_rate": float("inf")}, "min_speed_for_yaw_rate"),
        ({"official_is_route": 1}, "official_is_route"),
    ],
)
def test_feature_config_validation(overrides: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"FeatureConfig.{field}"):
        FeatureConfig(**overrides)


def test_feature_config_defaults() -> None:
    config = FeatureConfig()
    assert (config.num_agents, config.history_frames, config.num_static, config.max_ped_bike) == (32, 21, 5, 10)
    assert (config.num_lanes, config.lane_points, config.num_route_lanes, config.map_radius) == (70, 20, 25, 100.0)
    assert not config.official_is_route
