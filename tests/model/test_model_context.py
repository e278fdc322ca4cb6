"""SceneContext: cache vs recomputation, repeat_interleave vs separate calls, padding rules, gradients, errors."""

from __future__ import annotations

from dataclasses import replace
from typing import Union

import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model import FlowDriveNet, ModelConfig, SceneContext
from flowdrive_planner.model.decoder import masked_mean, modulate
from flowdrive_planner.model.layers import allowed_keys
from tests.model.scenes import make_net, random_scene, scene_batch, shared_net

FLAGS = [
    ModelConfig(),
    ModelConfig(decoder_sees_ego_kinematics=True, cross_attention_residual=True, first_token_always_valid=True),
]


def velocity_recomputed(
    net: FlowDriveNet, x_t: torch.Tensor, t: Union[torch.Tensor, float], context: SceneContext
) -> torch.Tensor:
    """The reference for the cache: ``net.velocity`` the official way, at full batch ``B`` = one row per candidate.

    Each row's pooled context and cross-attention keys/values are recomputed from ``context.tokens [B, N, D]`` and
    ``context.mask [B, N]``, the ego kinematics re-normalized from the raw ``context.ego_state [B, 10]``; no
    candidate grouping. ``x_t [B, T, 4]``, ``t [B]`` -> ``[B, T, 4]``.
    """
    decoder, tokens, padding = net.decoder, context.tokens, context.mask
    sample = torch.cat([context.ego_pose.unsqueeze(1).to(x_t.dtype), x_t], dim=1)  # [B, T + 1, 4]
    time = (torch.as_tensor(t).expand(x_t.shape[0]) * net.config.time_scale).to(torch.float32)  # [B]
    x = decoder.preproj(sample) + decoder.pos_emb[:, : sample.shape[1]]  # [B, T + 1, D]
    time_embedding = decoder.t_embedder(time)  # [B, D]
    condition = time_embedding + masked_mean(tokens, padding)  # [B, D]
    if decoder.ego_kinematics_emb is not None:
        mean, std = net.stats.tensors("ego_current_state", context.ego_state)
        kinematics = ((context.ego_state - mean) / std)[:, 4:8]  # [B, 4] normalized (vx, vy, ax, ay)
        condition = condition + decoder.ego_kinematics_emb(kinematics)  # [B, D]
    allowed = allowed_keys(padding)  # [B, 1, 1, N]
    for block in decoder.dit_blocks:
        shift1, scale1, gate1, shift2, scale2, gate2 = block.adaLN_modulation(condition).chunk(6, dim=1)
        x = x + gate1.unsqueeze(1) * block.attn.self_attention(modulate(block.norm1(x), shift1, scale1))
        x = x + gate2.unsqueeze(1) * block.mlp1(modulate(block.norm2(x), shift2, scale2))
        attended = block.cross_attn(block.norm3(x), tokens, allowed)  # keys/values of every row: [B, T + 1, D]
        x = x + attended if block.residual_cross else attended
        x = x + block.mlp2(block.norm4(x))  # [B, T + 1, D]
    return decoder.final_layer(x, time_embedding)[:, 1:]  # [B, T, 4]


@pytest.mark.parametrize("config", FLAGS, ids=["official", "all-flags"])
def test_cache_and_repeat_interleave_match_separate_calls(config: ModelConfig) -> None:
    net = shared_net(1, config)
    features = scene_batch(range(3))
    repeats = 4
    generator = torch.Generator().manual_seed(0)
    x = torch.randn(3 * repeats, 40, 4, generator=generator)
    t = torch.rand(3 * repeats, generator=generator)
    with torch.no_grad():
        context = net.encode(features)
        repeated = context.repeat_interleave(repeats)
        assert repeated.batch_size == 12 and repeated.num_scenes == 3
        cached = net.velocity(x, t, repeated)
        uncached = velocity_recomputed(net, x, t, repeated)
        torch.testing.assert_close(cached, uncached, rtol=0, atol=1e-5)
        for k in range(repeats):  # rows b * repeats + k belong to candidate k of scene b
            separate = net.velocity(x[k::repeats], t[k::repeats], context)
            torch.testing.assert_close(cached[k::repeats], separate, rtol=0, atol=1e-5)
        for b in range(3):  # each scene alone, its candidates as a batch of its own
            alone = net.encode(features[b]).repeat_interleave(repeats)
            rows = slice(b * repeats, (b + 1) * repeats)
            torch.testing.assert_close(net.velocity(x[rows], t[rows], alone), cached[rows], rtol=0, atol=1e-5)
        nested = context.repeat_interleave(2).repeat_interleave(2)
        assert torch.equal(net.velocity(x, t, nested), cached)


def test_repeated_views_share_storage() -> None:
    net = shared_net(0)
    with torch.no_grad():
        context = net.encode(random_scene(0))
    repeated = context.repeat_interleave(30)
    assert repeated.tokens.shape == (30, 107, 192) and repeated.mask.shape == (30, 107)
    assert repeated.ego_pose.shape == (30, 4) and repeated.ego_state.shape == (30, 10)
    assert repeated.pooled.shape == (30, 192)
    assert repeated.tokens.data_ptr() == context.tokens.data_ptr()  # an expanded view, no copy
    assert repeated.cache is context.cache  # keys/values computed once, at scene batch
    assert torch.equal(repeated.tokens[17], context.tokens[0])
    with pytest.raises(ValueError, match="expected repeats >= 1, got 0"):
        context.repeat_interleave(0)


def test_unbatched_features_are_a_batch_of_one() -> None:
    net = shared_net(0)
    scene = random_scene(5)
    x, t = torch.randn(1, 40, 4), torch.tensor([0.25])
    with torch.no_grad():
        single, batched = net.encode(scene), net.encode(scene.batched())
        assert single.batch_size == 1
        assert torch.equal(single.tokens, batched.tokens) and torch.equal(single.mask, batched.mask)
        assert torch.equal(net.velocity(x, t, single), net.velocity(x, t, batched))
        # a python float / 0-d tensor time is broadcast to the batch
        assert torch.equal(net.velocity(x, 0.25, single), net.velocity(x, t, single))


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


def _swap_first_two_agents(features: FlowDriveFeatures) -> FlowDriveFeatures:
    agents = features.neighbor_agents_past.clone()
    agents[:, [0, 1]] = agents[:, [1, 0]]
    return replace(features, neighbor_agents_past=agents)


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


def test_training_gradients_flow_through_the_cache() -> None:
    net = make_net(5).train()
    features = scene_batch(range(2))
    context = net.encode(features).repeat_interleave(2)
    velocity = net.velocity(torch.randn(4, 40, 4), torch.rand(4), context)
    velocity.square().mean().backward()
    cross = net.decoder.blocks[0].cross_attn.in_proj_weight.grad
    assert cross is not None and cross[192:].abs().sum() > 0  # key/value rows, used only via the cache
    for parameter in (
        net.encoder.lane_encoder.is_route_emb.weight,
        net.encoder.neighbor_encoder.type_emb.weight,
        net.encoder.pos_emb.weight,
        net.decoder.pos_emb,
    ):
        assert parameter.grad is not None and parameter.grad.abs().sum() > 0


def test_bad_inputs_raise_clear_errors() -> None:
    net = shared_net(0)
    scene = random_scene(0)
    with torch.no_grad():
        context = net.encode(scene).repeat_interleave(2)
    with pytest.raises(ValueError, match=r"x_t expected shape \[2, 40, 4\] \(context batch 2\), got \[1, 40, 4\]"):
        net.velocity(torch.zeros(1, 40, 4), torch.zeros(1), context)
    with pytest.raises(ValueError, match=r"t expected a float tensor of shape \[2\]"):
        net.velocity(torch.zeros(2, 40, 4), torch.zeros(3), context)
    with pytest.raises(ValueError, match="t expected a float tensor"):
        net.velocity(torch.zeros(2, 40, 4), torch.zeros(2, dtype=torch.int64), context)
    with pytest.raises(ValueError, match="expected FlowDriveFeatures, got dict"):
        net.encode({})  # type: ignore[arg-type]
    lane_fields = ("lanes", "lanes_speed_limit", "lanes_has_speed_limit", "lanes_is_route")
    small = replace(scene, **{name: getattr(scene, name)[:50] for name in lane_fields})
    with pytest.raises(ValueError, match=r"features.lanes expected leading sizes \[70, 20\].*got \[50, 20\]"):
        net.encode(small)
    route = scene.lanes_is_route.clone()
    route[0] = 3
    with pytest.raises(ValueError, match=r"lanes_is_route expected values in \{0, 1\}, got \[0, 1, 3\]"):
        net.encode(replace(scene, lanes_is_route=route))
