"""The DiT decoder: the per-scene cache against a per-row recomputation, the time embedding, the flags."""

from __future__ import annotations

import math
from typing import Union

import pytest
import torch

from flowdrive_planner.model import FlowDriveNet, ModelConfig, SceneContext
from flowdrive_planner.model.decoder import kept_keys, masked_mean, modulate, timestep_embedding
from flowdrive_planner.model.layers import allowed_keys
from tests.model.scenes import random_scene, scene_batch, shared_net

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


def test_kept_keys_leave_out_the_tokens_padded_in_every_scene() -> None:
    tokens = torch.arange(3 * 5 * 2, dtype=torch.float32).reshape(3, 5, 2)
    padding = torch.tensor(
        [[False, True, False, True, True], [True, True, False, True, False], [True, True, True, True, True]]
    )
    keys, allowed = kept_keys(tokens, padding)
    assert torch.equal(keys, tokens[:, [0, 2, 4]])  # columns 1 and 3 are padded everywhere
    assert allowed is not None and allowed.shape == (3, 1, 1, 3)
    assert allowed[:, 0, 0].tolist() == [[True, True, False], [False, True, True], [True, False, False]]
    keys, allowed = kept_keys(tokens[:1], torch.tensor([[False, True, False, True, True]]))
    assert torch.equal(keys, tokens[:1, [0, 2]]) and allowed is None  # one scene: its valid tokens, no mask
    keys, allowed = kept_keys(tokens[2:], padding[2:])  # nothing valid: token 0, attended alone
    assert torch.equal(keys, tokens[2:, :1]) and allowed is not None and allowed.tolist() == [[[[True]]]]
    keys, allowed = kept_keys(tokens, torch.zeros(3, 5, dtype=torch.bool))
    assert torch.equal(keys, tokens) and allowed is None


def test_a_scene_without_valid_tokens_beside_others_matches_the_full_key_set() -> None:
    net = shared_net(1, ModelConfig())
    features = scene_batch(range(2))
    generator = torch.Generator().manual_seed(1)
    x = torch.randn(2, 40, 4, generator=generator)
    t = torch.rand(2, generator=generator)
    with torch.no_grad():
        context = net.encode(features)
        empty = context.scene_mask.clone()
        empty[1] = True  # scene 1 sees no scene token at all (its tokens are zero, as the encoder pads)
        tokens = context.scene_tokens * (~empty).unsqueeze(-1)
        context = SceneContext(
            tokens, empty, context.scene_ego_pose, context.scene_ego_state, net.decoder.prepare(tokens, empty)
        )
        assert context.cache.cross_kv[0][0].shape[2] == int((~empty[0]).sum())  # scene 0's valid tokens only
        torch.testing.assert_close(
            net.velocity(x, t, context), velocity_recomputed(net, x, t, context), rtol=0, atol=1e-5
        )


def test_timestep_embedding_closed_form() -> None:
    embedding = timestep_embedding(torch.tensor([0.0, 3.0]), 256)
    assert embedding.shape == (2, 256)
    assert torch.equal(embedding[0, :128], torch.ones(128)) and not embedding[0, 128:].any()
    i = 5
    frequency = math.exp(-math.log(10000.0) * i / 128)
    assert embedding[1, i].item() == pytest.approx(math.cos(3.0 * frequency), abs=1e-6)
    assert embedding[1, 128 + i].item() == pytest.approx(math.sin(3.0 * frequency), abs=1e-6)


def test_cross_attention_residual_changes_the_function() -> None:
    base = shared_net(4)
    flagged = FlowDriveNet(ModelConfig(cross_attention_residual=True)).eval()
    flagged.load_state_dict(base.state_dict())
    scene, x, t = random_scene(2), torch.randn(1, 40, 4), torch.tensor([0.7])
    with torch.no_grad():
        difference = (flagged(scene, x, t) - base(scene, x, t)).abs().max()
    assert difference > 1e-3
