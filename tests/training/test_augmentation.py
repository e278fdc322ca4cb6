"""Ego-state augmentation: quintic closed forms, exact SE2 re-centring, identity at zero perturbation, clamps."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.training.augmentation import AugmentationConfig, augment, perturb_ego_state, refit_future
from flowdrive_planner.training.quintic import evaluate_quintic, quintic_coefficients
from flowdrive_planner.training.recenter import recenter, recenter_future, se2_inverse, wrap_angle_tensor
from tests.training.helpers import arc_future, random_features

ZERO = AugmentationConfig(low=(0.0,) * 9, high=(0.0,) * 9, probability=1.0)


def _equal(a: FlowDriveFeatures, b: FlowDriveFeatures, atol: float = 0.0) -> None:
    for name, value in a.as_dict().items():
        other = getattr(b, name)
        assert value.dtype == other.dtype, name
        if atol == 0.0:
            assert torch.equal(value, other), name
        else:
            torch.testing.assert_close(value, other, atol=atol, rtol=0.0, msg=name)


def _padding(features: FlowDriveFeatures) -> dict:
    fields = ("neighbor_agents_past", "static_objects", "lanes", "route_lanes")
    return {name: (getattr(features, name) == 0).all(-1) for name in fields}


def test_quintic_meets_its_boundary_conditions() -> None:
    g = torch.Generator().manual_seed(0)
    p0, v0, a0, p1, v1, a1 = (torch.randn(6, 2, generator=g, dtype=torch.float64) * 5 for _ in range(6))
    duration = 2.1
    coefficients = quintic_coefficients(p0, v0, a0, p1, v1, a1, duration)
    value, first, second = evaluate_quintic(coefficients, torch.tensor([0.0, duration], dtype=torch.float64))
    for got, start, end in ((value, p0, p1), (first, v0, v1), (second, a0, a1)):
        torch.testing.assert_close(got[..., 0], start, atol=1e-10, rtol=0)
        torch.testing.assert_close(got[..., 1], end, atol=1e-9, rtol=0)


def test_quintic_reproduces_any_quintic_from_its_boundary_values() -> None:
    g = torch.Generator().manual_seed(1)
    truth = torch.randn(4, 6, generator=g, dtype=torch.float64)
    ends = torch.tensor([0.0, 1.7], dtype=torch.float64)
    value, first, second = evaluate_quintic(truth, ends)
    fitted = quintic_coefficients(value[:, 0], first[:, 0], second[:, 0], value[:, 1], first[:, 1], second[:, 1], 1.7)
    torch.testing.assert_close(fitted, truth, atol=1e-9, rtol=0)
    with pytest.raises(ValueError, match="duration"):
        quintic_coefficients(value[:, 0], first[:, 0], second[:, 0], value[:, 1], first[:, 1], second[:, 1], 0.0)


def test_refit_of_consistent_straight_motion_is_exact() -> None:
    speed = torch.tensor([3.0, 12.0])
    future = arc_future(2, speed, torch.zeros(2))
    state = torch.zeros(2, 9)
    state[:, 3] = speed  # x, y, yaw = 0; vx = speed; no acceleration or yaw rate
    refit = refit_future(future, state, AugmentationConfig())
    torch.testing.assert_close(refit, future, atol=1e-5, rtol=0)


def test_signed_acceleration_keeps_a_braking_ego_braking() -> None:
    t = torch.arange(1, 41, dtype=torch.float64) * 0.1
    x = 15.0 * t - 0.5 * 2.0 * t**2  # braking at 2 m/s^2 from 15 m/s
    future = torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], -1).float()[None]
    state = torch.tensor([[0.0, 0.0, 0.0, 15.0, 0.0, -2.0, 0.0, 0.0, 0.0]])
    signed = refit_future(future, state, AugmentationConfig())
    official = refit_future(future, state, AugmentationConfig(signed_acceleration=False))
    error_signed = (signed[0, :20, 0] - future[0, :20, 0]).abs().max()
    error_official = (official[0, :20, 0] - future[0, :20, 0]).abs().max()
    assert error_signed < 0.02 < error_official  # |a| = +2 makes the official refit overshoot


def test_zero_perturbation_is_the_identity() -> None:
    g = torch.Generator().manual_seed(2)
    features = random_features(6, g)
    future = arc_future(6, torch.full((6,), 8.0), torch.linspace(-0.05, 0.05, 6))
    for config in (ZERO, AugmentationConfig(probability=0.0), AugmentationConfig(enabled=False)):
        out = augment(features, future, config, torch.Generator().manual_seed(3))
        assert not out.perturbed.any()
        _equal(out.features, features)
        assert torch.equal(out.future, future)


def test_recentring_is_an_exact_se2_round_trip_and_keeps_padding() -> None:
    g = torch.Generator().manual_seed(4)
    features = random_features(5, g)
    future = arc_future(5, torch.full((5,), 6.0), torch.linspace(-0.1, 0.1, 5))
    pose = torch.stack(
        [
            torch.randn(5, generator=g) * 3,
            torch.randn(5, generator=g) * 3,
            (torch.rand(5, generator=g) * 2 - 1) * math.pi,
        ],
        -1,
    )
    moved = recenter(features, pose)
    padding = _padding(features)
    for name, mask in _padding(moved).items():
        assert torch.equal(mask, padding[name]), name  # zero rows stay zero, valid rows stay non-zero
    back = recenter(moved, se2_inverse(pose))
    _equal(back, features, atol=2e-5)
    future_back = recenter_future(recenter_future(future, pose), se2_inverse(pose))
    torch.testing.assert_close(future_back[..., :2], future[..., :2], atol=2e-5, rtol=0)
    torch.testing.assert_close(
        wrap_angle_tensor(future_back[..., 2] - future[..., 2]), torch.zeros(5, 40), atol=1e-5, rtol=0
    )


def test_recentring_hand_case() -> None:
    features = random_features(1, torch.Generator().manual_seed(5))
    values = features.as_dict()
    lanes = values["lanes"].clone()
    lanes[0, 0, 0, :4] = torch.tensor([1.0, 3.0, 0.0, 1.0])  # point (1, 3), direction +y
    agents = values["neighbor_agents_past"].clone()
    agents[0, 0, -1, :6] = torch.tensor([1.0, 2.0, 0.0, 1.0, 0.0, 5.0])  # at the new origin, heading +y, v = +y
    values.update(lanes=lanes, neighbor_agents_past=agents)
    pose = torch.tensor([[1.0, 2.0, math.pi / 2]])  # new frame at (1, 2) facing +y
    moved = recenter(FlowDriveFeatures(**values), pose)
    torch.testing.assert_close(moved.lanes[0, 0, 0, :4], torch.tensor([1.0, 0.0, 1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(
        moved.neighbor_agents_past[0, 0, -1, :6], torch.tensor([0.0, 0, 1, 0, 5, 0]), atol=1e-6, rtol=0
    )
    future = torch.tensor([[[1.0, 4.0, math.pi / 2]]])
    torch.testing.assert_close(recenter_future(future, pose), torch.tensor([[[2.0, 0.0, 0.0]]]), atol=1e-6, rtol=0)


def test_augmentation_perturbs_within_bounds_refits_2_s_and_recentres() -> None:
    g = torch.Generator().manual_seed(6)
    fast, slow = random_features(6, g, speed=9.0), random_features(2, g, speed=1.5)
    features = FlowDriveFeatures.collate([fast, slow])
    future = arc_future(8, features.ego_current_state[:, 4], torch.linspace(-0.04, 0.04, 8))
    config = AugmentationConfig(probability=1.0)
    out = augment(features, future, config, torch.Generator().manual_seed(7))
    assert out.perturbed.tolist() == [True] * 6 + [False] * 2  # |vx| >= 2 m/s only
    pose = out.pose
    assert torch.all(pose[:, 0] == 0) and torch.all(pose[:, 1].abs() <= 0.75) and torch.all(pose[:, 2].abs() <= 0.35)
    assert torch.all(pose[:6, 1:].abs() > 0)
    ego = out.features.ego_current_state
    torch.testing.assert_close(ego[:, :4], torch.tensor([[0.0, 0.0, 1.0, 0.0]]).expand(8, 4), atol=1e-6, rtol=0)
    # poses from index 20 on are the logged ones, only re-centred; everything else in the scene too
    torch.testing.assert_close(out.future[:, 20:], recenter_future(future, pose)[:, 20:], atol=0, rtol=0)
    reference = recenter(features, pose)
    for name in ("neighbor_agents_past", "static_objects", "lanes", "route_lanes", "lanes_speed_limit"):
        assert torch.equal(getattr(out.features, name), getattr(reference, name)), name
    for name, mask in _padding(out.features).items():
        assert torch.equal(mask, _padding(features)[name]), name
    # the refit starts at the perturbed ego (the new origin) and joins the logged pose 20 smoothly
    assert torch.all(out.future[:6, 0, :2].norm(dim=-1) < 1.5)  # one 0.1 s step at <= 10 m/s from the origin
    steps = (out.future[:6, 1:25, :2] - out.future[:6, :24, :2]).norm(dim=-1)
    assert torch.all((steps - 0.9).abs() < 0.25)  # about 9 m/s * 0.1 s everywhere: no jump at the seam
    # unperturbed rows are untouched
    _equal(out.features[6:], slow)
    assert torch.equal(out.future[6:], future[6:])


def test_clamps_speed_yaw_rate_and_steering() -> None:
    ego = torch.zeros(2, 10)
    ego[:, 2], ego[:, 4] = 1.0, torch.tensor([2.5, 10.0])
    lows = [0.0] * 9
    lows[3], lows[8] = -3.0, 2.0  # vx - 3 m/s, yaw rate + 2 rad/s
    config = AugmentationConfig(probability=1.0, low=tuple(lows), high=tuple(lows))
    state, perturbed = perturb_ego_state(ego, config, torch.Generator().manual_seed(0))
    assert perturbed.all()
    assert state[0, 3] == 0.0 and state[0, 7] == 0.0  # vx clamped to 0, below 0.2 m/s: no steering
    assert state[1, 3] == 7.0 and state[:, 8].tolist() == pytest.approx([0.85, 0.85])
    assert float(state[1, 7]) == pytest.approx(math.atan(0.85 * config.wheel_base_m / 7.0), abs=1e-6)


def test_draws_come_from_the_given_generator_only() -> None:
    g = torch.Generator().manual_seed(8)
    features = random_features(4, g)
    future = arc_future(4, torch.full((4,), 8.0), torch.zeros(4))
    global_state = torch.get_rng_state()
    a = augment(features, future, AugmentationConfig(), torch.Generator().manual_seed(9))
    b = augment(features, future, AugmentationConfig(), torch.Generator().manual_seed(9))
    c = augment(features, future, AugmentationConfig(), torch.Generator().manual_seed(10))
    assert torch.equal(torch.get_rng_state(), global_state)
    assert torch.equal(a.future, b.future) and torch.equal(a.pose, b.pose)
    assert not torch.equal(a.pose, c.pose)


def test_bad_inputs_raise_clear_errors() -> None:
    features = random_features(2, torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match=r"future: expected shape \[2, T, 3\]"):
        augment(features, torch.zeros(3, 40, 3), AugmentationConfig())
    with pytest.raises(ValueError, match="batched"):
        augment(features[0], torch.zeros(40, 3), AugmentationConfig())
    with pytest.raises(ValueError, match=r"pose: expected a float tensor of shape \[2, 3\]"):
        recenter(features, torch.zeros(2, 2))
    with pytest.raises(ValueError, match="low <= high"):
        AugmentationConfig(low=(1.0,) * 9, high=(0.0,) * 9)
    with pytest.raises(ValueError, match="probability"):
        replace(AugmentationConfig(), probability=1.5)
