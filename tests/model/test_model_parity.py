"""Parity with the official network: the official-format checkpoint + the official forward outputs (fixture)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Tuple

import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model import FlowDriveNet, ModelConfig, import_official_checkpoint


@pytest.fixture(scope="module")
def fixture(reference_dir: Path) -> Dict[str, Any]:
    return torch.load(reference_dir / "official_parity_seed0.pt", weights_only=True)


@pytest.fixture(scope="module")
def checkpoint_path(reference_dir: Path) -> Path:
    path = reference_dir / "official_checkpoint_seed0.pth"
    if not path.is_file():
        pytest.skip(f"official checkpoint fixture not found at {path}")
    return path


def param_order(reference_dir: Path) -> List[Tuple[str, str, Tuple[int, ...]]]:
    lines = (reference_dir / "param_order.tsv").read_text().splitlines()[1:]
    rows = [line.split("\t") for line in lines if line.strip()]
    return [
        (module, name, tuple(int(s) for s in shape.strip("()").split(",") if s.strip()))
        for module, _, name, shape in rows
    ]


def test_registration_order_equals_official(reference_dir: Path) -> None:
    net = FlowDriveNet()
    reference = param_order(reference_dir)
    for module in ("encoder", "decoder"):
        ours = [(name, tuple(p.shape)) for name, p in getattr(net, module).named_parameters()]
        theirs = [(name, shape) for m, name, shape in reference if m == module]
        assert ours == theirs, module
    assert len(list(net.encoder.parameters())) == 152 and len(list(net.decoder.parameters())) == 99


@pytest.mark.parametrize("first_token_always_valid", [False, True])
def test_official_forward_parity(
    fixture: Dict[str, Any], checkpoint_path: Path, first_token_always_valid: bool
) -> None:
    """encode reproduces the official encoding and mask; velocity = -official velocity within 1e-5.

    Neighbour slot 0 is filled in every fixture scene, so the token-0 quirk does not act and both settings match.
    """
    config = ModelConfig(first_token_always_valid=first_token_always_valid)
    net = import_official_checkpoint(checkpoint_path, config=config)
    assert not net.training
    features = FlowDriveFeatures.from_official_dict(fixture["raw"])
    assert bool((features.neighbor_agents_past[:, 0] != 0).any(dim=-1).any(dim=-1).all())
    with torch.no_grad():
        context = net.encode(features)
        assert torch.equal(context.mask, fixture["mask"])
        valid = ~fixture["mask"]
        torch.testing.assert_close(context.tokens[valid], fixture["encoding"][valid], rtol=0, atol=1e-5)
        assert not context.tokens[fixture["mask"]].any() and not fixture["encoding"][fixture["mask"]].any()
        # token 0 of the official decoder input is the normalized current ego pose
        torch.testing.assert_close(fixture["x_t"][:, 0], context.ego_pose, rtol=0, atol=0)
        torch.testing.assert_close(context.ego_pose, torch.tensor([[-0.5, 0.0, 1.0, 0.0]]).expand(4, 4))
        torch.testing.assert_close(context.ego_state, fixture["raw"]["ego_current_state"], rtol=0, atol=0)
        t = (fixture["k"].to(torch.float64) / 2000.0).to(torch.float32)
        torch.testing.assert_close(t.to(torch.float64), fixture["t"], rtol=0, atol=1e-7)
        velocity = net.velocity(fixture["x_t"][:, 1:], t, context)
    expected = -fixture["velocity_official"][:, 1:]
    assert velocity.shape == (4, 40, 4)
    assert (velocity - expected).abs().max().item() <= 1e-5


def test_official_parity_with_candidates(fixture: Dict[str, Any], checkpoint_path: Path) -> None:
    """The grouped (repeated) path reproduces the official outputs as well."""
    net = import_official_checkpoint(checkpoint_path)
    features = FlowDriveFeatures.from_official_dict(fixture["raw"])
    t = (fixture["k"].to(torch.float64) / 2000.0).to(torch.float32)
    with torch.no_grad():
        context = net.encode(features).repeat_interleave(3)
        x_t = fixture["x_t"][:, 1:].repeat_interleave(3, dim=0)
        velocity = net.velocity(x_t, t.repeat_interleave(3), context)
    expected = -fixture["velocity_official"][:, 1:].repeat_interleave(3, dim=0)
    assert (velocity - expected).abs().max().item() <= 1e-5


def test_flow_time_maps_to_official_step_index() -> None:
    """t = k / 2000 in float32 gives the integer k for the 8 official inference steps (time_scale 2000)."""
    steps = torch.tensor([0, 285, 571, 856, 1142, 1427, 1713, 1999])
    net = FlowDriveNet()
    scaled = net._scaled_time((steps.double() / 2000).float(), 8, torch.zeros(1))
    assert torch.equal(scaled, steps.float())
