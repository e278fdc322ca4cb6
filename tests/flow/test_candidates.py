"""K candidates from one context in one batch: layout, equivalence with separate calls, branching."""

from __future__ import annotations

from typing import List

import pytest
import torch

from flowdrive_planner.flow.guidance import GuidanceConfig
from flowdrive_planner.flow.sampler import euler_sample, sample_candidates

CONFIG = GuidanceConfig(lateral_offsets_m=(0.0, 6.5, -6.5), longitudinal_factors=(1.0, 1.2))  # K = 6, F = 2


def _noise(batch: int, rows: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(batch, rows, 40, 4, generator=torch.Generator().manual_seed(seed))


def test_output_layout_and_offset_assignment(context_factory) -> None:
    # Zero field: candidate (b, s) = noise + delta with lateral offset s % M and stretch factor s // M.
    context = context_factory(2, speed=0.0)
    noise = _noise(2, 6)
    out = sample_candidates(lambda x, t, c: torch.zeros_like(x), context, CONFIG, noise=noise)
    assert out.shape == (2, 6, 40, 4)
    end_shift_m = (out - noise)[:, :, -1, :2] * 20
    for s in range(6):
        lateral = CONFIG.lateral_offsets_m[s % 3]
        length_m = torch.linalg.vector_norm(noise[:, s, -1, :2] - noise[:, s, 0, :2], dim=-1) * 20
        stretch_m = (CONFIG.longitudinal_factors[s // 3] - 1.0) * length_m
        torch.testing.assert_close(end_shift_m[:, s, 1], torch.full((2,), lateral), rtol=1e-5, atol=1e-4)
        torch.testing.assert_close(end_shift_m[:, s, 0], stretch_m, rtol=1e-5, atol=1e-4)


def test_k_candidates_in_one_call_equal_k_separate_calls(context_factory, velocity) -> None:
    context = context_factory(3, speed=4.0)
    noise = _noise(3, 6)
    together = sample_candidates(velocity, context, CONFIG, noise=noise)
    lateral, factors = CONFIG.candidate_offsets()
    for s in range(6):
        single = GuidanceConfig(lateral_offsets_m=(lateral[s],), longitudinal_factors=(factors[s],))
        alone = sample_candidates(velocity, context, single, noise=noise[:, s : s + 1])
        assert torch.equal(together[:, s], alone[:, 0])
    for b in range(3):  # and scene by scene
        scene = type(context)(context.target[b : b + 1], context.ego_state[b : b + 1], context.ego_pose[b : b + 1])
        alone = sample_candidates(velocity, scene, CONFIG, noise=noise[b : b + 1])
        assert torch.equal(together[b], alone[0])


def test_unguided_candidates_equal_plain_euler_per_row(context_factory, velocity) -> None:
    context = context_factory(2)
    noise = _noise(2, 4)
    out = sample_candidates(velocity, context, 4, noise=noise, schedule="official")
    expected = euler_sample(velocity, noise.reshape(8, 40, 4), context.repeat_interleave(4), schedule="official")
    assert torch.equal(out, expected.reshape(2, 4, 40, 4))


def test_zero_offset_config_equals_unguided_sampling(context_factory, velocity) -> None:
    context = context_factory(2, speed=3.0)
    noise = _noise(2, 6)
    zero = GuidanceConfig(lateral_offsets_m=(0.0, 0.0, 0.0), longitudinal_factors=(1.0, 1.0))
    assert torch.equal(
        sample_candidates(velocity, context, zero, noise=noise), sample_candidates(velocity, context, 6, noise=noise)
    )


@pytest.mark.parametrize("schedule", ["uniform", "official"])
def test_branching_equals_independent_with_noise_shared_per_group(context_factory, velocity, schedule) -> None:
    context = context_factory(2, speed=12.0)
    base = _noise(2, 2)  # one per group (longitudinal factor)
    shared = base.repeat_interleave(3, dim=1)  # candidate s gets base[s // M]
    branching = sample_candidates(velocity, context, CONFIG, noise=base, mode="branching", schedule=schedule)
    independent = sample_candidates(velocity, context, CONFIG, noise=shared, schedule=schedule)
    assert torch.equal(branching, independent)


def test_branching_evaluates_fewer_rows_before_the_injection(context_factory, velocity) -> None:
    rows: List[int] = []

    def counting(x: torch.Tensor, t: torch.Tensor, c: object) -> torch.Tensor:
        rows.append(x.shape[0])
        return velocity(x, t, c)

    sample_candidates(
        counting, context_factory(2), GuidanceConfig(), mode="branching", generator=torch.Generator().manual_seed(0)
    )
    assert rows == [2 * 6] * 4 + [2 * 30] * 4


def test_one_context_batch_per_call_and_model_objects(context_factory, velocity) -> None:
    class Net:
        def __init__(self) -> None:
            self.contexts: List[int] = []

        def velocity(self, x: torch.Tensor, t: torch.Tensor, context) -> torch.Tensor:
            self.contexts.append(context.batch_size)
            return velocity(x, t, context)

    net = Net()
    out = sample_candidates(net, context_factory(2), GuidanceConfig(), generator=torch.Generator().manual_seed(1))
    assert out.shape == (2, 30, 40, 4)
    assert net.contexts == [60] * 8


def test_generator_reproducibility(context_factory, velocity) -> None:
    context = context_factory(1)
    a = sample_candidates(velocity, context, CONFIG, generator=torch.Generator().manual_seed(3))
    b = sample_candidates(velocity, context, CONFIG, generator=torch.Generator().manual_seed(3))
    c = sample_candidates(velocity, context, CONFIG, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
    with torch.inference_mode():
        d = sample_candidates(velocity, context, CONFIG, generator=torch.Generator().manual_seed(3), mode="branching")
    assert d.shape == (1, 6, 40, 4)


def test_bad_inputs_raise(context_factory, velocity) -> None:
    context = context_factory(2)
    with pytest.raises(ValueError, match="candidates"):
        sample_candidates(velocity, context, 0)
    with pytest.raises(ValueError, match="branching"):
        sample_candidates(velocity, context, 4, mode="branching")
    with pytest.raises(ValueError, match="mode"):
        sample_candidates(velocity, context, 4, mode="tree")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"noise: expected shape \[2, 2, T, D\]"):
        sample_candidates(velocity, context, CONFIG, noise=_noise(2, 6), mode="branching")
    with pytest.raises(ValueError, match="model"):
        sample_candidates(42, context, 4)
