"""shape_only_network: the names, shapes and dtypes of the real network's state dict, without memory."""

from __future__ import annotations

import pytest
import torch

from flowdrive_planner.model import FlowDriveNet, ModelConfig
from flowdrive_planner.model.shapes import shape_only_network
from tests.training.helpers import TINY


@pytest.mark.parametrize(
    "config",
    [
        ModelConfig(),
        TINY,
        ModelConfig(decoder_sees_ego_kinematics=True, adaln_zero_init=True, cross_attention_residual=True),
    ],
)
def test_the_shapes_are_those_of_the_real_network(config: ModelConfig) -> None:
    real = {name: (tuple(v.shape), v.dtype) for name, v in FlowDriveNet(config).state_dict().items()}
    meta = shape_only_network(config).state_dict()
    assert {name: (tuple(v.shape), v.dtype) for name, v in meta.items()} == real
    assert all(v.is_meta for v in meta.values())


def test_a_huge_config_gives_meta_tensors_and_leaves_no_mode_behind() -> None:
    net = shape_only_network(ModelConfig(hidden_dim=65536, num_heads=8))  # ~600 G parameters, no storage
    assert net.decoder.pos_emb.shape[-1] == 65536 and net.decoder.pos_emb.is_meta
    assert torch.equal(torch.ones(3).mul_(2), torch.full((3,), 2.0))  # in-place ops work again afterwards
    assert not torch.empty(1).is_meta
