"""Moderated guidance: candidate layout, the exact injected displacement, zero guidance == no guidance."""

from __future__ import annotations

import math

import pytest
import torch

from flowdrive_planner.flow.guidance import GuidanceConfig, ModeratedGuidance, horizon_weights
from flowdrive_planner.flow.sampler import euler_sample


def _zero_field(x: torch.Tensor, t: torch.Tensor, context: object) -> torch.Tensor:
    return torch.zeros_like(x)


def _ego(batch: int, vx: float = 0.0, vy: float = 0.0, heading: float = 0.0) -> tuple:
    ego_state = torch.zeros(batch, 10)
    ego_state[:, 4], ego_state[:, 5] = vx, vy
    ego_pose = torch.tensor([[-0.5, 0.0, math.cos(heading), math.sin(heading)]]).repeat(batch, 1)
    return ego_state, ego_pose


def _dyadic_noise(rows: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.randint(-32, 32, (rows, 40, 4), generator=generator).float() / 8


def test_default_candidate_set_is_the_official_one() -> None:
    config = GuidanceConfig()
    assert (config.num_groups, config.num_lateral, config.num_candidates) == (6, 5, 30)
    lateral, factors = config.candidate_offsets()
    assert lateral[:5] == (0.0, 6.5, -6.5, 12.5, -12.5) and lateral[5:10] == lateral[:5]
    assert factors == (1.0,) * 30
    config = GuidanceConfig(lateral_offsets_m=(1.0, 2.0), longitudinal_factors=(0.5, 1.0, 2.0))
    lateral, factors = config.candidate_offsets()
    for s in range(6):
        assert lateral[s] == (1.0, 2.0)[s % 2] and factors[s] == (0.5, 1.0, 2.0)[s // 2]


def test_horizon_weights() -> None:
    beta = horizon_weights(40)
    assert beta.shape == (40,) and beta[0] == 1 / 40 and beta[-1] == 1.0


def test_injected_displacement_is_exactly_beta_times_offsets_along_the_ego_axes() -> None:
    # Dyadic inputs make every intermediate exact, so the comparison is bit for bit. With a zero velocity field the
    # sample is the noise until the injection and stays at noise + delta afterwards.
    config = GuidanceConfig(
        lateral_offsets_m=(5.0, -2.5),
        longitudinal_factors=(1.5,),
        attenuation_gain=0.25,  # speed 5 m/s of 10 -> a = 1 - 0.25 * 0.5 = 0.875
    )
    ego_state, ego_pose = _ego(1, vx=3.0, vy=4.0)
    guidance = ModeratedGuidance.for_candidates(config, ego_state, ego_pose)
    x0 = _dyadic_noise(2)
    x0[:, 0, :2] = torch.tensor([[0.0, 0.0], [0.5, -0.25]])
    x0[:, -1, :2] = torch.tensor([[0.75, 1.0], [-0.5, 0.5]])  # L = 1.25 for both rows
    out = euler_sample(_zero_field, x0, None, guidance=guidance)

    beta = torch.arange(1, 41, dtype=torch.float32) / 40
    d_lat = torch.tensor([5.0 / 20 * 0.875, -2.5 / 20 * 0.875])
    d_lon = torch.tensor([0.5 * 1.25, 0.5 * 1.25])
    n, tau = torch.tensor([0.0, 1.0]), torch.tensor([1.0, 0.0])
    delta_xy = beta[None, :, None] * (d_lat[:, None, None] * n + d_lon[:, None, None] * tau)
    expected = x0.clone()
    expected[..., :2] = x0[..., :2] + delta_xy
    assert torch.equal(out, expected)
    assert torch.equal(out[..., 2:], x0[..., 2:])  # cos, sin untouched


def test_official_lateral_offsets_in_metres_with_speed_attenuation() -> None:
    # Official: end-of-horizon shift of d * (1 - 0.3 * min(v / 10, 1)): 6.5 m at standstill, 4.55 m at >= 10 m/s.
    config = GuidanceConfig()
    for speed, factor in ((0.0, 1.0), (5.0, 0.85), (12.0, 0.7)):
        ego_state, ego_pose = _ego(1, vx=speed)
        guidance = ModeratedGuidance.for_candidates(config, ego_state, ego_pose)
        x0 = torch.randn(30, 40, 4, generator=torch.Generator().manual_seed(0))
        shift_m = (euler_sample(_zero_field, x0, None, guidance=guidance) - x0) * 20  # normalized -> m
        lateral = torch.tensor([0.0, 6.5, -6.5, 12.5, -12.5]).repeat(6) * factor
        torch.testing.assert_close(shift_m[:, -1, 1], lateral, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(shift_m[:, 0, 1], lateral / 40, rtol=1e-5, atol=1e-5)
        assert torch.all(shift_m[..., 0] == 0)


def test_attenuation_can_be_switched_off() -> None:
    ego_state, _ = _ego(2, vx=30.0)
    assert torch.equal(GuidanceConfig(speed_attenuation=False).attenuation(ego_state), torch.ones(2))
    torch.testing.assert_close(GuidanceConfig().attenuation(ego_state), torch.full((2,), 0.7))


def test_ego_heading_direction_follows_the_ego_pose() -> None:
    # A current heading of +90 degrees turns "left" into ego -x.
    config = GuidanceConfig(lateral_offsets_m=(10.0,), longitudinal_factors=(1.0,), speed_attenuation=False)
    ego_state, ego_pose = _ego(1, heading=math.pi / 2)
    guidance = ModeratedGuidance.for_candidates(config, ego_state, ego_pose)
    delta = guidance.displacement(torch.zeros(1, 40, 4))
    torch.testing.assert_close(delta[0, -1, :2], torch.tensor([-0.5, 0.0]), rtol=0, atol=1e-7)


def test_longitudinal_stretch_moves_point_k_by_length_times_f_minus_1_times_k_over_h() -> None:
    config = GuidanceConfig(lateral_offsets_m=(0.0,), longitudinal_factors=(0.5, 2.0))
    ego_state, ego_pose = _ego(1)
    guidance = ModeratedGuidance.for_candidates(config, ego_state, ego_pose)
    x = torch.zeros(2, 40, 4)
    x[:, :, 0] = torch.linspace(0.0, 3.0, 40)  # L = 3 along +x
    delta = guidance.displacement(x)
    k = torch.arange(1, 41) / 40
    torch.testing.assert_close(delta[0, :, 0], 3.0 * -0.5 * k)
    torch.testing.assert_close(delta[1, :, 0], 3.0 * 1.0 * k)
    assert torch.all(delta[..., 1:] == 0)


def test_lane_direction_uses_per_point_tangents_tensor_or_function() -> None:
    config = GuidanceConfig(lateral_offsets_m=(4.0,), longitudinal_factors=(1.0,), speed_attenuation=False)
    ego_state, ego_pose = _ego(2)
    angles = torch.linspace(0.0, math.pi / 2, 40)
    tangents = torch.stack((angles.cos(), angles.sin()), dim=-1)[None].repeat(2, 1, 1) * 3.0  # not unit length
    expected_normal = torch.stack((-angles.sin(), angles.cos()), dim=-1)
    beta = torch.arange(1, 41) / 40
    for given in (tangents, lambda x_t: tangents):
        guidance = ModeratedGuidance.for_candidates(config, ego_state, ego_pose, lane_tangents=given)
        assert guidance.direction == "lane"  # given tangents select the lane direction
        delta = guidance.displacement(torch.zeros(2, 40, 4))
        for b in range(2):
            torch.testing.assert_close(delta[b, :, :2], beta[:, None] * 0.2 * expected_normal)


def test_zero_guidance_equals_no_guidance_bit_for_bit(context_factory, velocity) -> None:
    context = context_factory(6, speed=7.0)
    config = GuidanceConfig(lateral_offsets_m=(0.0, 0.0, 0.0), longitudinal_factors=(1.0, 1.0))
    guidance = ModeratedGuidance.for_candidates(config, context.ego_state[:1], context.ego_pose[:1])
    x0 = torch.randn(6, 40, 4, generator=torch.Generator().manual_seed(5))
    for schedule in ("uniform", "official"):
        guided = euler_sample(velocity, x0, context, guidance=guidance, schedule=schedule)
        plain = euler_sample(velocity, x0, context, schedule=schedule)
        assert torch.equal(guided, plain)


def test_nonzero_guidance_changes_only_the_steps_after_the_injection(context_factory, velocity) -> None:
    context = context_factory(2)
    seen = {"plain": [], "guided": []}

    def recording(key: str):
        def fn(x: torch.Tensor, t: torch.Tensor, c: object) -> torch.Tensor:
            seen[key].append(x.clone())
            return velocity(x, t, c)

        return fn

    config = GuidanceConfig(lateral_offsets_m=(6.5,), longitudinal_factors=(1.0,))
    guidance = ModeratedGuidance.for_candidates(config, context.ego_state, context.ego_pose)
    x0 = torch.randn(2, 40, 4, generator=torch.Generator().manual_seed(6))
    euler_sample(recording("plain"), x0, context)
    euler_sample(recording("guided"), x0, context, guidance=guidance)
    for i in range(8):
        same = torch.equal(seen["plain"][i], seen["guided"][i])
        assert same == (i <= 3), i  # calls 0..3 precede the injection after the update of step 3


def test_bad_configs_raise() -> None:
    with pytest.raises(ValueError, match="lateral_offsets_m"):
        GuidanceConfig(lateral_offsets_m=())
    with pytest.raises(ValueError, match="injection_times"):
        GuidanceConfig(injection_times=(0.0,))
    with pytest.raises(ValueError, match="injection_times"):
        GuidanceConfig(injection_times=(0.6, 0.5))
    with pytest.raises(ValueError, match="attenuation_gain"):
        GuidanceConfig(attenuation_gain=1.5)
    with pytest.raises(ValueError, match="longitudinal_factors"):
        GuidanceConfig(longitudinal_factors=(float("nan"),))
    ego_state, ego_pose = _ego(1)
    guidance = ModeratedGuidance.for_candidates(GuidanceConfig(), ego_state, ego_pose)
    assert guidance.direction == "ego_heading"  # the default without tangents (the only one the planner uses)
    with pytest.raises(ValueError, match="lane_tangents"):
        ModeratedGuidance(guidance.lateral, guidance.stretch, guidance.heading, (0.5,), direction="lane")
    with pytest.raises(ValueError, match=r"x_t: expected shape \[30, H, D>=2\]"):
        guidance.displacement(torch.zeros(29, 40, 4))
    with pytest.raises(ValueError, match="ego_pose"):
        ModeratedGuidance.for_candidates(GuidanceConfig(), ego_state, ego_pose[:, :3])
