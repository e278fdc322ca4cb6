"""Config validation, parameter count, initialisation and the deviation flags."""

from __future__ import annotations

import math

import pytest
import torch

from flowdrive_planner.model import FlowDriveNet, ModelConfig
from flowdrive_planner.model.layers import timestep_embedding
from tests.model.scenes import random_scene, shared_net


def test_default_parameter_count_is_official() -> None:
    net = FlowDriveNet()
    assert net.num_parameters() == 5_533_316
    assert sum(p.numel() for p in net.encoder.parameters()) == 1_799_296
    assert sum(p.numel() for p in net.decoder.parameters()) == 3_734_020
    assert net.config.num_tokens == 107


def test_config_round_trip_and_validation() -> None:
    config = ModelConfig(adaln_zero_init=True, cross_attention_residual=True, hidden_dim=96, num_heads=4)
    assert ModelConfig.from_dict(config.to_dict()) == config
    assert ModelConfig.from_dict({}) == ModelConfig()
    with pytest.raises(ValueError, match=r"ModelConfig: unknown keys \['bogus'\]; expected a subset of \['action_dim'"):
        ModelConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="hidden_dim: expected a multiple of num_heads=7"):
        ModelConfig(num_heads=7)
    with pytest.raises(ValueError, match=r"dropout: expected a probability in \[0, 1\), got 1\.5"):
        ModelConfig(dropout=1.5)
    with pytest.raises(ValueError, match="horizon: expected a positive int, got 0"):
        ModelConfig(horizon=0)
    with pytest.raises(ValueError, match="adaln_zero_init: expected a bool, got 1"):
        ModelConfig(adaln_zero_init=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"time_scale: expected a finite number > 0, got -1\.0"):
        ModelConfig(time_scale=-1.0)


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


def test_cross_attention_residual_changes_the_function() -> None:
    base = shared_net(4)
    flagged = FlowDriveNet(ModelConfig(cross_attention_residual=True)).eval()
    flagged.load_state_dict(base.state_dict())
    scene, x, t = random_scene(2), torch.randn(1, 40, 4), torch.tensor([0.7])
    with torch.no_grad():
        difference = (flagged(scene, x, t) - base(scene, x, t)).abs().max()
    assert difference > 1e-3


def test_timestep_embedding_closed_form() -> None:
    embedding = timestep_embedding(torch.tensor([0.0, 3.0]), 256)
    assert embedding.shape == (2, 256)
    assert torch.equal(embedding[0, :128], torch.ones(128)) and not embedding[0, 128:].any()
    i = 5
    frequency = math.exp(-math.log(10000.0) * i / 128)
    assert embedding[1, i].item() == pytest.approx(math.cos(3.0 * frequency), abs=1e-6)
    assert embedding[1, 128 + i].item() == pytest.approx(math.sin(3.0 * frequency), abs=1e-6)
