"""Scenes the constructors accept are planned, and what was validated is what is planned (issue 15 regressions)."""

from __future__ import annotations

import dataclasses
import logging
import warnings
from typing import List

import numpy as np
import pytest
import torch

from flowdrive_planner.planning import CoreConfig, FlowDriveCore, Plan
from flowdrive_planner.scene import AgentTracks, EgoState, Lane, MapView, Scene

from .scenes import HISTORY, LANE_WIDTH, lead_vehicle_scene, small_net, straight_road

MODES = ("flowdrive", "flowdrive_star")


def _plan(scene: Scene, mode: str, seed: int = 3) -> Plan:
    return FlowDriveCore(small_net(), CoreConfig(mode=mode)).plan(scene, torch.Generator().manual_seed(seed))


def _warnings(caplog: pytest.LogCaptureFixture) -> List[logging.LogRecord]:
    return [record for record in caplog.records if record.levelno >= logging.WARNING]


@pytest.mark.parametrize("mode", MODES)
def test_nan_written_after_construction_never_reaches_plan(mode: str) -> None:
    base = lead_vehicle_scene()
    ego = base.ego
    arrays = {
        "time_s": np.array(ego.time_s),
        "rear_axle": np.array(ego.rear_axle),
        "velocity": np.array(ego.velocity),
        "acceleration": np.array(ego.acceleration),
        "yaw_rate": np.array(ego.yaw_rate),
    }
    scene = dataclasses.replace(base, ego=EgoState(**arrays))
    expected = _plan(scene, mode)
    # The caller's own arrays, written after construction, are not the scene's ...
    arrays["time_s"][-1] = arrays["yaw_rate"][-1] = arrays["rear_axle"][-1, 0] = np.nan
    # ... and the scene's arrays refuse writes.
    for array, index in ((scene.ego.time_s, -1), (scene.ego.yaw_rate, -1), (scene.ego.rear_axle, (-1, 0))):
        with pytest.raises(ValueError, match="read-only"):
            array[index] = np.nan
    plan = _plan(scene, mode)
    assert not plan.fallback and np.all(np.isfinite(plan.poses))
    np.testing.assert_array_equal(plan.poses, expected.poses)


def test_absurd_ego_speed_is_refused_at_construction() -> None:
    ego = lead_vehicle_scene().ego
    with pytest.raises(
        ValueError, match=r"^EgoState\.velocity: expected speeds <= MAX_SPEED_MPS = 100 m/s, got 1e\+06"
    ):
        EgoState(ego.time_s, ego.rear_axle, np.tile([1e6, 0.0], (HISTORY, 1)), ego.acceleration)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", ["no_frames", "never_valid", "not_valid_now"])
def test_agents_without_a_current_frame_are_dropped(mode: str, kind: str, caplog: pytest.LogCaptureFixture) -> None:
    base = lead_vehicle_scene()
    frames = 0 if kind == "no_frames" else HISTORY
    valid = np.ones((3, frames), dtype=bool)
    if kind == "never_valid":
        valid[:] = False
    elif kind == "not_valid_now":
        valid[:, -1] = False
    ghosts = AgentTracks(
        ("g0", "g1", "g2"),
        np.array([0, 1, 2]),
        np.tile([12.0, -LANE_WIDTH / 2, 0.0], (3, frames, 1)),  # on ego's lane, 12 m ahead (if they counted)
        np.zeros((3, frames, 2)),
        np.ones((3, frames, 2)),
        valid,
    )
    empty = _plan(dataclasses.replace(base, agents=AgentTracks.empty(frames)), mode)
    with caplog.at_level(logging.WARNING):
        plan = _plan(dataclasses.replace(base, agents=ghosts), mode)
    assert not plan.fallback and not _warnings(caplog)
    np.testing.assert_array_equal(plan.poses, empty.poses)  # the same plan as without them


@pytest.mark.parametrize("mode", MODES)
def test_lane_with_collapsed_centerline_is_planned(mode: str, caplog: pytest.LogCaptureFixture) -> None:
    base = lead_vehicle_scene()
    point = np.array([[5.0, -LANE_WIDTH / 2]] * 2)  # the centreline collapses to one point under ego's path
    left, right = np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([[0.0, -LANE_WIDTH], [10.0, -LANE_WIDTH]])
    stub = Lane("stub", point, left, right, "rb0")
    scene = dataclasses.replace(base, map=MapView((*straight_road(), stub)))
    with caplog.at_level(logging.WARNING):
        plan = _plan(scene, mode)
    assert not plan.fallback and not _warnings(caplog) and np.all(np.isfinite(plan.poses))


def test_lane_collapsing_to_a_point_never_reaches_the_planner() -> None:
    """The lane whose polylines collapse to one point (its polygon was a Point, which the drivable area rejected
    inside plan(), so FlowDrive* always fell back) is refused where it is built; the map without it plans."""
    point = np.array([[5.0, -LANE_WIDTH / 2]] * 2)
    with pytest.raises(ValueError, match=r"^Lane\[dot\]\.polygon: expected a lane area > 0 m\^2, got a Point"):
        Lane("dot", point, point, point, "rb0")
    assert not _plan(lead_vehicle_scene(), "flowdrive_star").fallback


@pytest.mark.parametrize("mode", MODES)
def test_read_only_scene_arrays_plan_without_a_warning(mode: str) -> None:
    """No step writes into the scene's arrays (a write would fall back) or hands them to torch without a copy
    (torch warns about non-writable arrays)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = _plan(lead_vehicle_scene(), mode)
    assert not plan.fallback, plan.fallback_reason
