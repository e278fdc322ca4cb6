"""Post-processing: smoothing closed forms, bounds as properties, stationary candidates, headings, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from flowdrive_planner.planning.postprocess import (
    PostprocessConfig,
    Postprocessor,
    bound_speed_profile,
    enforce_speed_bounds,
    headings_from_motion,
    postprocess_candidates,
    segment_speeds,
    smooth_poses,
)

T = 40
DT = 0.1
F64 = torch.float64
TIMES = torch.arange(1, T + 1, dtype=F64) * DT


def with_origin(poses: torch.Tensor) -> torch.Tensor:
    return torch.cat([torch.zeros(*poses.shape[:-2], 1, 3, dtype=poses.dtype), poses], dim=-2)


def speeds_of(poses: torch.Tensor) -> torch.Tensor:
    """Segment speeds [..., T] of ego-frame poses [..., T, 3] (from the current pose at the origin)."""
    return segment_speeds(with_origin(poses)[..., :2], DT)


def accelerations_of(poses: torch.Tensor, initial_speed: float) -> torch.Tensor:
    speeds = speeds_of(poses)
    start = torch.full((*speeds.shape[:-1], 1), initial_speed, dtype=speeds.dtype)
    return torch.diff(torch.cat([start, speeds], dim=-1), dim=-1) / DT


def straight(speed_profile: torch.Tensor, heading: float = 0.0) -> torch.Tensor:
    """Poses [T, 3] along ``heading`` with segment speeds ``speed_profile`` [T] (headings = the direction)."""
    distance = torch.cumsum(speed_profile * DT, dim=0)
    return torch.stack(
        [distance * math.cos(heading), distance * math.sin(heading), torch.full_like(distance, heading)], dim=-1
    )


def velocity(vx: float, vy: float = 0.0) -> torch.Tensor:
    return torch.tensor([vx, vy], dtype=F64)


# -- smoothing ----------------------------------------------------------------------------------------------------
def test_one_smoothing_pass_matches_the_kernel_and_keeps_first_and_last() -> None:
    poses = torch.tensor([[0.0, 0.0, 0.0], [1.0, 4.0, 0.3], [2.0, 0.0, 0.0], [3.0, 0.0, 0.6]], dtype=F64)
    smoothed = smooth_poses(poses, passes=1)
    torch.testing.assert_close(smoothed[0], poses[0], rtol=0, atol=0)
    torch.testing.assert_close(smoothed[-1], poses[-1], rtol=0, atol=0)
    # interior points: 0.25 prev + 0.5 self + 0.25 next (from the previous pass, not sequentially updated)
    torch.testing.assert_close(smoothed[1, :2], torch.tensor([1.0, 2.0], dtype=F64))
    torch.testing.assert_close(smoothed[2, :2], torch.tensor([2.0, 1.0], dtype=F64))
    # headings: unweighted circular mean of the 3-window
    torch.testing.assert_close(smoothed[1, 2], torch.tensor(math.atan2(math.sin(0.3), 1 + math.cos(0.3) + 1)).to(F64))
    expected = math.atan2(math.sin(0.3) + math.sin(0.6), math.cos(0.3) + 1 + math.cos(0.6))
    torch.testing.assert_close(smoothed[2, 2], torch.tensor(expected, dtype=F64))


def test_heading_smoothing_is_circular_across_pi() -> None:
    poses = torch.tensor([[0.0, 0.0, math.pi - 0.1], [1.0, 0.0, -math.pi + 0.1], [2.0, 0.0, math.pi - 0.1]], dtype=F64)
    smoothed = smooth_poses(poses, passes=1)
    # the circular mean of (pi - 0.1, -pi + 0.1, pi - 0.1) is near pi (a plain mean would give about 1.0)
    assert abs(abs(float(smoothed[1, 2])) - (math.pi - 0.1 / 3)) < 1e-3


def test_smoothing_keeps_the_current_pose_over_four_passes() -> None:
    generator = torch.Generator().manual_seed(3)
    poses = with_origin(torch.randn(5, T, 3, generator=generator, dtype=F64) * 3)
    smoothed = smooth_poses(poses, passes=4)
    assert torch.equal(smoothed[:, 0], torch.zeros(5, 3, dtype=F64))
    assert torch.equal(smoothed[:, -1], poses[:, -1])
    # and in the full pipeline the output has T rows (the current pose dropped again)
    out = postprocess_candidates(poses[:, 1:], velocity(0.0), None, PostprocessConfig(recompute_headings=False))
    assert out.shape == (5, T, 3)


def test_smoothing_leaves_a_straight_line_unchanged() -> None:
    poses = with_origin(straight(torch.full((T,), 10.0, dtype=F64)))
    torch.testing.assert_close(smooth_poses(poses, 4), poses, rtol=0, atol=1e-12)


# -- speed and acceleration bounds ----------------------------------------------------------------------------------
def test_speed_profile_closed_form_from_standstill() -> None:
    raw = torch.full((T,), 10.0, dtype=F64)
    bounded = bound_speed_profile(raw, 0.0, None)
    expected = torch.clamp(2.2 * DT * torch.arange(1, T + 1, dtype=F64), max=10.0)
    torch.testing.assert_close(bounded, expected, rtol=0, atol=1e-12)


def test_speed_profile_brakes_at_a_min_down_to_the_limit_when_starting_above_it() -> None:
    raw = torch.full((T,), 20.0, dtype=F64)
    bounded = bound_speed_profile(raw, 16.0, 12.0)
    expected = torch.clamp(16.0 - 3.8 * DT * torch.arange(1, T + 1, dtype=F64), min=12.0)
    torch.testing.assert_close(bounded, expected, rtol=0, atol=1e-12)


def test_a_feasible_profile_is_returned_bit_for_bit() -> None:
    raw = 8.0 + 0.5 * torch.sin(torch.arange(T, dtype=F64) * 0.3)  # |dv/dt| <= 1.5 m/s^2
    assert torch.equal(bound_speed_profile(raw, 8.0, 13.0), raw)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    ego_speed=st.floats(0.0, 15.0),
    limit=st.floats(1.0, 20.0),
    scale=st.floats(0.0, 25.0),
)
def test_bounds_hold_for_random_candidates(seed: int, ego_speed: float, limit: float, scale: float) -> None:
    generator = torch.Generator().manual_seed(seed)
    ego_speed = min(ego_speed, limit)  # starting above the limit, braking at a_min takes priority (test above)
    speed = scale * torch.rand(6, T, generator=generator, dtype=F64)
    heading = torch.cumsum(0.2 * torch.randn(6, T, generator=generator, dtype=F64), dim=-1)
    steps = torch.stack([speed * torch.cos(heading), speed * torch.sin(heading)], dim=-1) * DT
    poses = torch.cat([torch.cumsum(steps, dim=-2), heading[..., None]], dim=-1)
    out = postprocess_candidates(poses, velocity(ego_speed), limit)
    assert torch.isfinite(out).all()
    accelerations = accelerations_of(out, ego_speed)
    assert float(accelerations.max()) <= 2.2 + 1e-6
    assert float(accelerations.min()) >= -3.8 - 1e-6
    assert float(speeds_of(out).max()) <= limit + 1e-6


def test_speed_limit_caps_a_fast_candidate_with_the_acceleration_bound() -> None:
    poses = straight(torch.full((T,), 20.0, dtype=F64))[None]
    out = postprocess_candidates(poses, velocity(10.0), 15.0)
    speeds = speeds_of(out)[0]
    expected = torch.clamp(10.0 + 2.2 * DT * torch.arange(1, T + 1, dtype=F64), max=15.0)
    torch.testing.assert_close(speeds, expected, rtol=0, atol=1e-9)
    torch.testing.assert_close(out[0, :, 1], torch.zeros(T, dtype=F64), rtol=0, atol=1e-12)  # still on the line


def test_corrected_segments_keep_their_direction_and_later_points_shift_rigidly() -> None:
    # a path of two straight pieces (0 deg, then 40 deg) driven too fast; ego already at 10 m/s along x
    heading = torch.where(torch.arange(T) < 20, 0.0, math.radians(40)).to(F64)
    speed = torch.full((T,), 10.0, dtype=F64)
    speed[5] = 14.0  # one segment accelerates too hard
    steps = torch.stack([speed * torch.cos(heading), speed * torch.sin(heading)], dim=-1) * DT
    poses = torch.cat([torch.cumsum(steps, dim=0), heading[:, None]], dim=-1)[None]
    out = enforce_speed_bounds(poses, velocity(10.0), None)
    new_steps = torch.diff(with_origin(out)[0, :, :2], dim=0)
    old_steps = torch.diff(with_origin(poses)[0, :, :2], dim=0)
    torch.testing.assert_close(torch.atan2(new_steps[:, 1], new_steps[:, 0]), heading, rtol=0, atol=1e-12)
    torch.testing.assert_close(new_steps[5].norm(), torch.tensor(10.22, dtype=F64) * DT)
    others = torch.arange(T) != 5
    assert torch.equal(new_steps[others], old_steps[others])  # untouched segments keep their vectors exactly


def test_first_segment_turns_towards_the_ego_velocity() -> None:
    # ego drives along +x at 10 m/s; the candidate starts along +y at 10 m/s
    poses = straight(torch.full((T,), 10.0, dtype=F64), heading=math.pi / 2)[None]
    out = enforce_speed_bounds(poses, velocity(10.0), None)
    first = out[0, 0, :2] / DT
    assert float((first - velocity(10.0)).norm()) <= 3.8 * DT + 1e-9


def test_stationary_candidate_stays_put_next_to_a_violating_one() -> None:
    stationary = torch.zeros(T, 3, dtype=F64)
    stationary[:, 2] = 0.01 * torch.randn(T, generator=torch.Generator().manual_seed(0), dtype=F64)
    violating = straight(torch.full((T,), 20.0, dtype=F64))  # jumps to 20 m/s from standstill, over the limit
    out = postprocess_candidates(torch.stack([stationary, violating]), velocity(0.0), 10.0)
    assert float(speeds_of(out)[0].sum() * DT) <= 1e-3  # total distance [m] of the stationary candidate
    assert float(out[0, :, :2].abs().max()) == 0.0
    assert float(speeds_of(out)[1, 0]) == pytest.approx(0.22)


def test_a_stopping_candidate_brakes_at_a_min_along_its_heading() -> None:
    speed = torch.zeros(T, dtype=F64)
    speed[:3] = 10.0  # stops dead after 0.3 s: infeasible
    poses = straight(speed, heading=0.3)[None]
    out = postprocess_candidates(poses, velocity(10.0 * math.cos(0.3), 10.0 * math.sin(0.3)), None)
    speeds = speeds_of(out)[0]
    assert float(accelerations_of(out, 10.0).min()) >= -3.8 - 1e-9
    assert float(speeds[-1]) == pytest.approx(0.0, abs=1e-9)
    steps = torch.diff(with_origin(out)[0, :, :2], dim=0)
    moving = speeds > 1e-6
    torch.testing.assert_close(
        torch.atan2(steps[moving, 1], steps[moving, 0]), torch.full((int(moving.sum()),), 0.3, dtype=F64)
    )


def test_a_smooth_feasible_curve_is_nearly_unchanged() -> None:
    radius, speed = 30.0, 10.0
    theta = speed * TIMES / radius
    arc = torch.stack([radius * torch.sin(theta), radius * (1 - torch.cos(theta)), theta], dim=-1)[None]
    out = postprocess_candidates(arc, velocity(speed), 15.0)
    assert float((out[..., :2] - arc[..., :2]).norm(dim=-1).max()) < 0.05  # [m] the smoothing pulls 3 cm inward
    assert float((out[..., 2] - arc[..., 2]).abs().max()) < 0.05  # [rad]
    line = straight(torch.full((T,), speed, dtype=F64))[None]
    torch.testing.assert_close(postprocess_candidates(line, velocity(speed), 15.0), line, rtol=0, atol=1e-12)


# -- headings -------------------------------------------------------------------------------------------------------
def test_headings_follow_the_corrected_motion() -> None:
    poses = straight(torch.full((T,), 5.0, dtype=F64), heading=math.pi / 4)
    poses[:, 2] = 0.0  # wrong network headings (within 90 degrees of the motion)
    out = postprocess_candidates(poses[None], velocity(5 / math.sqrt(2), 5 / math.sqrt(2)), None)
    torch.testing.assert_close(out[0, :, 2], torch.full((T,), math.pi / 4, dtype=F64), rtol=0, atol=1e-9)
    official = PostprocessConfig(recompute_headings=False)
    kept = postprocess_candidates(poses[None], velocity(5 / math.sqrt(2), 5 / math.sqrt(2)), None, official)
    torch.testing.assert_close(kept[0, :, 2], torch.zeros(T, dtype=F64), rtol=0, atol=1e-12)


def test_headings_hold_while_stopped_and_flip_when_reversing() -> None:
    speed = torch.zeros(T, dtype=F64)
    speed[:10] = 2.0
    poses = straight(speed, heading=0.5)
    held = headings_from_motion(poses[None], poses[None, :, 2])[0]
    torch.testing.assert_close(held, torch.full((T,), 0.5, dtype=F64), rtol=0, atol=1e-12)
    backwards = straight(torch.full((T,), 2.0, dtype=F64), heading=math.pi)  # moving towards -x ...
    backwards[:, 2] = 0.0  # ... while facing +x: reversing
    reversing = headings_from_motion(backwards[None], backwards[None, :, 2])[0]
    torch.testing.assert_close(reversing, torch.zeros(T, dtype=F64), rtol=0, atol=1e-12)
    stationary = torch.zeros(1, T, 3, dtype=F64)
    assert torch.equal(
        headings_from_motion(stationary, torch.full((1, T), 0.2, dtype=F64)), torch.zeros(1, T, dtype=F64)
    )


# -- interface ------------------------------------------------------------------------------------------------------
def test_float32_and_batch_shapes_are_preserved() -> None:
    poses = torch.randn(2, 3, T, 3, generator=torch.Generator().manual_seed(1))
    out = Postprocessor()(poses, torch.tensor([3.0, 0.0]), torch.tensor([[10.0], [12.0]]))
    assert out.shape == poses.shape and out.dtype == torch.float32


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"local_poses: expected a tensor of shape \[\.\.\., T, 3\]"):
        postprocess_candidates(torch.zeros(T, 4), velocity(0.0))
    with pytest.raises(ValueError, match=r"ego_velocity: expected shape \[\.\.\., 2\]"):
        postprocess_candidates(torch.zeros(1, T, 3), torch.zeros(3))
    with pytest.raises(ValueError, match=r"PostprocessConfig\.min_acceleration_mps2"):
        PostprocessConfig(min_acceleration_mps2=1.0)
    with pytest.raises(ValueError, match=r"PostprocessConfig\.smoothing_passes"):
        PostprocessConfig(smoothing_passes=-1)
    with pytest.raises(ValueError, match="unknown keys"):
        PostprocessConfig.from_dict({"passes": 2})
    config = PostprocessConfig(smoothing_passes=2, first_step_max_velocity_change_mps2=None)
    assert PostprocessConfig.from_dict(config.to_dict()) == config


def test_numpy_reference_of_the_recurrence() -> None:
    rng = np.random.default_rng(0)
    raw = rng.uniform(0, 20, size=(4, T))
    start, limit = 6.0, 11.0
    expected = np.zeros_like(raw)
    for k in range(4):  # the plain scalar loop, for reference
        previous = start
        for t in range(T):
            low = max(previous - 0.38, 0.0)
            value = min(min(max(raw[k, t], low), previous + 0.22), max(limit, low))
            expected[k, t] = previous = value
    got = bound_speed_profile(torch.from_numpy(raw), start, limit).numpy()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
