"""FlowDriveNet and SceneContext: parameter count, initialisation, repeated views, batching, gradients,
errors."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from flowdrive_planner.model import FlowDriveNet, ModelConfig
from tests.model.scenes import make_net, random_scene, scene_batch, shared_net


def test_default_parameter_count_is_official() -> None:
    net = FlowDriveNet()
    assert net.num_parameters() == 5_533_316
    assert sum(p.numel() for p in net.encoder.parameters()) == 1_799_296
    assert sum(p.numel() for p in net.decoder.parameters()) == 3_734_020
    assert net.config.num_tokens == 107


def test_official_initialisation() -> None:
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = FlowDriveNet()
    enc, dec = net.encoder, net.decoder
    # Linear biases zero, LayerNorm 1 / 0, xavier bound for a Linear weight
    assert not enc.pos_emb.bias.any() and not dec.blocks[0].mlp1[0].bias.any()
    assert torch.all(enc.fusion.norm.weight == 1) and not enc.fusion.norm.bias.any()
    bound = math.sqrt(6.0 / (192 + 768))
    weight = dec.blocks[0].mlp1[0].weight
    assert weight.abs().max() <= bound and weight.abs().max() > 0.9 * bound
    # attention input projection: one xavier draw over [3D, D]
    assert enc.fusion.blocks[0].attn.in_proj_weight.abs().max() <= math.sqrt(6.0 / (576 + 192))
    # N(0, 0.02) pieces
    for tensor in (
        enc.neighbor_encoder.type_emb.weight,
        enc.lane_encoder.is_route_emb.weight,
        dec.t_embedder.mlp[0].weight,
        dec.pos_emb,
    ):
        assert 0.012 < tensor.std().item() < 0.028
    # not adaLN-Zero by default
    assert dec.blocks[0].adaLN_modulation[1].weight.abs().sum() > 0


def test_adaln_zero_init_gives_zero_velocity() -> None:
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = FlowDriveNet(ModelConfig(adaln_zero_init=True)).eval()
    for block in net.decoder.blocks:
        assert not block.adaLN_modulation[1].weight.any() and not block.adaLN_modulation[1].bias.any()
    assert not net.decoder.final_layer.output_linear.weight.any()
    with torch.no_grad():
        velocity = net(random_scene(0), torch.randn(1, 40, 4), torch.tensor([0.3]))
    assert torch.equal(velocity, torch.zeros(1, 40, 4))


def test_ego_kinematics_flag_adds_zero_initialised_parameters_last() -> None:
    base = shared_net(3)
    config = ModelConfig(decoder_sees_ego_kinematics=True)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        flagged = FlowDriveNet(config).eval()
    assert flagged.num_parameters() == base.num_parameters() + 4 * 192 + 192
    names = [name for name, _ in flagged.decoder.named_parameters()]
    assert names[-2:] == ["ego_kinematics_emb.weight", "ego_kinematics_emb.bias"]
    assert names[:-2] == [name for name, _ in base.decoder.named_parameters()]
    missing, unexpected = flagged.load_state_dict(base.state_dict(), strict=False)
    assert missing == ["decoder.ego_kinematics_emb.weight", "decoder.ego_kinematics_emb.bias"] and not unexpected
    slow, fast = random_scene(1), random_scene(1)
    fast.ego_current_state[4] = 20.0  # vx [m/s]
    x, t = torch.randn(1, 40, 4), torch.tensor([0.5])
    with torch.no_grad():
        # zero-initialised: the same function as the official network, blind to speed
        torch.testing.assert_close(flagged(slow, x, t), base(slow, x, t), rtol=0, atol=1e-6)
        torch.testing.assert_close(flagged(fast, x, t), flagged(slow, x, t), rtol=0, atol=0)
        assert torch.equal(base(fast, x, t), base(slow, x, t))
        flagged.decoder.ego_kinematics_emb.weight.normal_(0, 0.1)  # type: ignore[union-attr]
        assert (flagged(fast, x, t) - flagged(slow, x, t)).abs().max() > 1e-4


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
