"""ReferencePath: arc length, curvature, Frenet round trips, projection; the quintic lateral decay."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.world.synthetic.maneuvers import quintic_decay
from flowdrive_planner.world.synthetic.path import ReferencePath


def _circle(radius: float = 20.0) -> ReferencePath:
    angles = np.linspace(0.0, np.pi / 2, 400)
    return ReferencePath.from_polyline(np.stack([radius * np.sin(angles), radius - radius * np.cos(angles)], -1))


def test_circle_length_and_curvature() -> None:
    path = _circle(20.0)
    assert path.length == pytest.approx(np.pi / 2 * 20.0, rel=1e-3)
    middle = path.curvature[20:-20]
    assert np.allclose(middle, 1.0 / 20.0, rtol=0.02)  # left turn: positive


def test_frenet_round_trip_and_projection() -> None:
    path = _circle(30.0)
    s = np.array([3.0, 11.5, 27.0])
    d = np.array([0.8, -1.2, 0.0])
    poses = path.frenet_to_global(s, d)
    s_back, d_back = path.project(poses[:, :2])
    assert np.allclose(s_back, s, atol=0.02)
    assert np.allclose(d_back, d, atol=0.02)


def test_straight_extension_beyond_ends() -> None:
    path = ReferencePath.from_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]))
    assert np.allclose(path.position(np.array([-5.0, 15.0])), [[-5.0, 0.0], [15.0, 0.0]])
    s, d = path.project(np.array([[14.0, 2.0]]))
    assert s[0] == pytest.approx(14.0)
    assert d[0] == pytest.approx(2.0)


def test_heading_of_offset_slope() -> None:
    path = ReferencePath.from_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]))
    pose = path.frenet_to_global(np.array(5.0), np.array(1.0), 0.1)
    assert pose[2] == pytest.approx(np.arctan(0.1))


def test_bad_polyline_is_rejected() -> None:
    with pytest.raises(ValueError, match="positive length"):
        ReferencePath.from_polyline(np.array([[1.0, 1.0], [1.0, 1.0]]))


def test_quintic_decay_boundary_conditions() -> None:
    length = 25.0
    value, slope, bend = quintic_decay(np.array([0.0, length, length + 5.0, -1.0]), length, 1.5, 0.2, 0.01)
    assert value[0] == pytest.approx(1.5) and slope[0] == pytest.approx(0.2) and bend[0] == pytest.approx(0.01)
    assert value[1] == pytest.approx(0.0, abs=1e-12) and slope[1] == 0.0 and bend[1] == 0.0
    assert value[2] == 0.0
    x = np.linspace(0.0, length, 2001)
    e, de, dde = quintic_decay(x, length, 1.5, 0.2, 0.01)
    assert np.allclose(np.gradient(e, x)[1:-1], de[1:-1], atol=1e-3)
    assert np.allclose(np.gradient(de, x)[1:-1], dde[1:-1], atol=1e-3)
