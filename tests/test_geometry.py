"""SE2 transforms, angle wrapping and polyline resampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flowdrive_planner.geometry import (
    global_to_local_points,
    global_to_local_poses,
    global_to_local_vectors,
    local_to_global_points,
    local_to_global_poses,
    local_to_global_vectors,
    polyline_lengths,
    resample_polyline,
    resample_polylines,
    rotation_matrix,
    wrap_angle,
)

anchors = st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-10.0, 10.0)).map(np.array)


def test_known_transform() -> None:
    anchor = np.array([10.0, 5.0, np.pi / 2])
    np.testing.assert_allclose(global_to_local_points(np.array([10.0, 8.0]), anchor), [3.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(global_to_local_points(np.array([7.0, 5.0]), anchor), [0.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(global_to_local_vectors(np.array([1.0, 0.0]), anchor), [0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(
        global_to_local_poses(np.array([10.0, 8.0, np.pi]), anchor), [3.0, 0.0, np.pi / 2], atol=1e-12
    )
    np.testing.assert_allclose(rotation_matrix(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(anchor=anchors, seed=st.integers(0, 1000))
def test_round_trips(anchor: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1e4, 1e4, (4, 3, 2))
    poses = np.concatenate([points, rng.uniform(-np.pi, np.pi, (4, 3, 1))], -1)
    np.testing.assert_allclose(
        local_to_global_points(global_to_local_points(points, anchor), anchor), points, atol=1e-8
    )
    np.testing.assert_allclose(
        local_to_global_vectors(global_to_local_vectors(points, anchor), anchor), points, atol=1e-8
    )
    back = local_to_global_poses(global_to_local_poses(poses, anchor), anchor)
    np.testing.assert_allclose(back[..., :2], poses[..., :2], atol=1e-8)
    np.testing.assert_allclose(wrap_angle(back[..., 2] - poses[..., 2]), 0.0, atol=1e-9)
    # the inverse direction too, and distances are preserved
    np.testing.assert_allclose(
        global_to_local_points(local_to_global_points(points, anchor), anchor), points, atol=1e-8
    )
    local = global_to_local_points(points, anchor)
    np.testing.assert_allclose(
        np.linalg.norm(local[0, 0] - local[1, 2]), np.linalg.norm(points[0, 0] - points[1, 2]), rtol=1e-9
    )


def test_inputs_not_modified() -> None:
    poses = np.array([[1.0, 2.0, 3.0]])
    copy = poses.copy()
    global_to_local_poses(poses, np.array([1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(poses, copy)


@settings(max_examples=100, deadline=None)
@given(angle=st.floats(-1e3, 1e3))
def test_wrap_angle_range_and_equivalence(angle: float) -> None:
    wrapped = float(wrap_angle(angle))
    assert -np.pi < wrapped <= np.pi
    assert np.isclose(np.cos(wrapped), np.cos(angle), atol=1e-9) and np.isclose(
        np.sin(wrapped), np.sin(angle), atol=1e-9
    )


def test_wrap_angle_boundaries() -> None:
    np.testing.assert_allclose(
        wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.0, -3 * np.pi])), [np.pi, np.pi, np.pi, 0.0, np.pi]
    )
    assert wrap_angle(np.pi / 2).shape == ()


def test_resample_spacing_and_endpoints() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [10.0, 0.0], [10.0, 5.0]])  # a repeated vertex, a corner
    resampled = resample_polyline(line, 16)
    assert resampled.shape == (16, 2)
    np.testing.assert_allclose(resampled[0], line[0])
    np.testing.assert_allclose(resampled[-1], line[-1])
    # the polyline is 15 m long: the k-th point lies on it at arc length k [m]
    s = np.arange(16.0)
    expected = np.where(s[:, None] <= 10.0, np.stack([s, 0 * s], -1), np.stack([0 * s + 10.0, s - 10.0], -1))
    np.testing.assert_allclose(resampled, expected, atol=1e-12)
    np.testing.assert_allclose(np.diff(polyline_lengths(resampled[:11])), 1.0)
    np.testing.assert_allclose(polyline_lengths(line), [0.0, 1.0, 1.0, 10.0, 15.0])


def test_resample_degenerate_and_batch() -> None:
    np.testing.assert_array_equal(resample_polyline(np.array([[2.0, 3.0]]), 4), np.tile([2.0, 3.0], (4, 1)))
    np.testing.assert_array_equal(resample_polyline(np.array([[2.0, 3.0], [2.0, 3.0]]), 3), np.tile([2.0, 3.0], (3, 1)))
    batch = resample_polylines([np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[0.0, 0.0], [0.0, 4.0]])], 3)
    np.testing.assert_allclose(batch, [[[0, 0], [1, 0], [2, 0]], [[0, 0], [0, 2], [0, 4]]])
    assert resample_polylines([], 5).shape == (0, 5, 2)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: global_to_local_points(np.zeros((3, 3)), np.zeros(3)), "points"),
        (lambda: global_to_local_points(np.zeros(2), np.zeros(2)), "anchor"),
        (lambda: global_to_local_poses(np.zeros((2, 2)), np.zeros(3)), "poses"),
        (lambda: local_to_global_vectors(np.array(1.0), np.zeros(3)), "vectors"),
        (lambda: resample_polyline(np.zeros((0, 2)), 5), "points"),
        (lambda: resample_polyline(np.zeros((2, 2, 2)), 5), "points"),
        (lambda: resample_polyline(np.zeros((3, 2)), 1), "num_points"),
    ],
)
def test_bad_shapes_raise(call: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()  # type: ignore[operator]
