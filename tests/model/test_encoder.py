"""The scene encoder: padding rules, the token-0 fix and the official quirk, empty scenes."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model import ModelConfig
from tests.model.scenes import random_scene, scene_batch, shared_net


def _swap_first_two_agents(features: FlowDriveFeatures) -> FlowDriveFeatures:
    agents = features.neighbor_agents_past.clone()
    agents[:, [0, 1]] = agents[:, [1, 0]]
    return replace(features, neighbor_agents_past=agents)


def test_padding_rules_and_masked_mean() -> None:
    net = shared_net(2)
    features = scene_batch(range(2))
    with torch.no_grad():
        context = net.encode(features)
    counts = (~context.mask).sum(dim=1)
    expected_valid = [3 + 0 + 10, 3 + 5 + 1 + 10 + 13]  # agents + statics + lanes per scene_batch's recipe
    assert counts.tolist() == expected_valid
    assert not context.tokens[context.mask].any()
    valid = (~context.mask).unsqueeze(-1)
    torch.testing.assert_close(context.pooled, (context.tokens * valid).sum(1) / counts[:, None], rtol=0, atol=1e-6)


def test_token_zero_fix_and_official_quirk() -> None:
    """Fixed: an empty slot 0 is padding and the result does not depend on which slot is empty (slot
    permutation equivariance). Official quirk: the empty slot 0 is attended and pooled, which changes the result."""
    fixed = shared_net(3)
    quirk = shared_net(3, ModelConfig(first_token_always_valid=True))
    empty_first = random_scene(7, first_agent=False).batched()
    empty_second = _swap_first_two_agents(empty_first)
    x, t = torch.randn(1, 40, 4), torch.tensor([0.6])
    with torch.no_grad():
        a, b = fixed.encode(empty_first), fixed.encode(empty_second)
        assert bool(a.mask[0, 0]) and not a.tokens[0, 0].any()
        torch.testing.assert_close(a.tokens[0, 1], b.tokens[0, 0], rtol=0, atol=1e-5)
        torch.testing.assert_close(a.tokens[0, 2:], b.tokens[0, 2:], rtol=0, atol=1e-5)
        torch.testing.assert_close(fixed.velocity(x, t, a), fixed.velocity(x, t, b), rtol=0, atol=1e-5)
        q = quirk.encode(empty_first)
        assert not bool(q.mask[0, 0]) and q.tokens[0, 0].abs().sum() > 0
        assert (q.tokens[0, 2:] - a.tokens[0, 2:]).abs().max() > 1e-3
        # with slot 0 filled, fix and quirk are the same network
        full = random_scene(7).batched()
        torch.testing.assert_close(quirk.encode(full).tokens, fixed.encode(full).tokens, rtol=0, atol=0)


@pytest.mark.parametrize("first_token_always_valid", [False, True])
@pytest.mark.parametrize("ego_zero", [False, True])
def test_empty_scene_is_finite(first_token_always_valid: bool, ego_zero: bool) -> None:
    net = shared_net(4, ModelConfig(first_token_always_valid=first_token_always_valid))
    scene = random_scene(0, num_agents=0, num_static=0, num_lanes=0).map(torch.zeros_like)
    if not ego_zero:
        scene.ego_current_state[2] = 1.0  # cos
    features = FlowDriveFeatures.collate([scene, random_scene(1)])
    with torch.no_grad():
        context = net.encode(features)
        velocity = net.velocity(torch.randn(2, 40, 4), torch.tensor([0.0, 1.0]), context)
    assert torch.isfinite(context.tokens).all() and torch.isfinite(velocity).all()
    assert bool(context.mask[0, 1:].all()) and not context.tokens[0, 1:].any()
    assert bool(context.mask[0, 0]) != first_token_always_valid
    if not first_token_always_valid:
        assert not context.pooled[0].any()
    # the empty scene does not disturb its batch neighbour
    with torch.no_grad():
        alone = net.encode(features[1])
    torch.testing.assert_close(context.tokens[1:], alone.tokens, rtol=0, atol=1e-5)
