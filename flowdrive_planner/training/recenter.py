"""Change of ego frame for a training batch: re-express features and ego futures in a new frame (batched SE2).

The new frame is given per sample as a pose ``[B, 3]`` = (x [m], y [m], yaw [rad]) *in the current ego frame*.
Points get ``R(-yaw) (p - (x, y))``, direction vectors (headings as cos/sin, velocities, accelerations, lane
segment and boundary offsets) get ``R(-yaw) v``, headings get ``wrap(h - yaw)``. Rows (last-axis vectors) that were
all zero before, i.e. padding, are all zero after. Speed limits, traffic lights, route flags, sizes and type one-hots
are untouched. ``recenter(recenter(f, pose), se2_inverse(pose))`` gives ``f`` back (up to float rounding).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import torch

from flowdrive_planner.features.layout import AgentChannel, EgoChannel, FlowDriveFeatures, LaneChannel, StaticChannel

__all__ = ["recenter", "recenter_future", "se2_inverse", "wrap_angle_tensor"]

Frame = Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]
Pair = Tuple[int, int]

_EGO_VECTORS: Sequence[Pair] = (
    (EgoChannel.COS, EgoChannel.SIN),
    (EgoChannel.VX, EgoChannel.VY),
    (EgoChannel.AX, EgoChannel.AY),
)
_AGENT_VECTORS: Sequence[Pair] = ((AgentChannel.COS, AgentChannel.SIN), (AgentChannel.VX, AgentChannel.VY))
_STATIC_VECTORS: Sequence[Pair] = ((StaticChannel.COS, StaticChannel.SIN),)
_LANE_VECTORS: Sequence[Pair] = (
    (LaneChannel.DX, LaneChannel.DY),
    (LaneChannel.LEFT_DX, LaneChannel.LEFT_DY),
    (LaneChannel.RIGHT_DX, LaneChannel.RIGHT_DY),
)


def wrap_angle_tensor(angle: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to (-pi, pi] [rad] on tensors (the torch counterpart of ``geometry.wrap_angle``)."""
    return angle - 2.0 * math.pi * torch.ceil((angle - math.pi) / (2.0 * math.pi))


def _check_pose(pose: torch.Tensor, batch: Optional[int]) -> None:
    ok = isinstance(pose, torch.Tensor) and pose.dim() == 2 and pose.shape[1] == 3 and pose.dtype.is_floating_point
    if not ok or (batch is not None and pose.shape[0] != batch):
        shape = f"{pose.dtype} {list(pose.shape)}" if isinstance(pose, torch.Tensor) else type(pose).__name__
        lead = "B" if batch is None else str(batch)
        raise ValueError(f"pose: expected a float tensor of shape [{lead}, 3] (x, y, yaw), got {shape}")


def se2_inverse(pose: torch.Tensor) -> torch.Tensor:
    """The inverse transform ``[B, 3]``: the old frame's pose expressed in the frame ``pose``."""
    _check_pose(pose, None)
    x, y, yaw = pose.unbind(-1)
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([-(c * x + s * y), s * x - c * y, wrap_angle_tensor(-yaw)], dim=-1)


def _frame(pose: torch.Tensor, like: torch.Tensor) -> Frame:
    """Per-sample x, y, cos, sin of ``pose`` shaped ``[B, 1, ..., 1]`` to broadcast over ``like[..., c]``."""
    shape = (pose.shape[0],) + (1,) * (like.dim() - 2)
    pose = pose.to(like.dtype)
    yaw = pose[:, 2]
    return (
        pose[:, 0].reshape(shape),
        pose[:, 1].reshape(shape),
        torch.cos(yaw).reshape(shape),
        torch.sin(yaw).reshape(shape),
    )


def _transform(
    tensor: torch.Tensor, pose: torch.Tensor, point: Pair, vectors: Sequence[Pair], keep_padding: bool = True
) -> torch.Tensor:
    """``tensor [B, ..., C]`` with channels ``point`` moved as a point and ``vectors`` rotated."""
    x, y, c, s = _frame(pose, tensor)
    out = tensor.clone()
    for (ix, iy), translate in [(point, True)] + [(pair, False) for pair in vectors]:
        u, v = tensor[..., ix], tensor[..., iy]
        if translate:
            u, v = u - x, v - y
        out[..., ix] = c * u + s * v
        out[..., iy] = -s * u + c * v
    if keep_padding:
        out = out.masked_fill((tensor == 0).all(dim=-1, keepdim=True), 0.0)
    return out


def recenter_future(future: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """Ego futures ``[B, T, 3]`` (x [m], y [m], heading [rad]) re-expressed in the frames ``pose [B, 3]``."""
    if not isinstance(future, torch.Tensor) or future.dim() != 3 or future.shape[-1] != 3:
        shape = list(future.shape) if isinstance(future, torch.Tensor) else type(future).__name__
        raise ValueError(f"future: expected shape [B, T, 3] (x, y, heading), got {shape}")
    _check_pose(pose, future.shape[0])
    out = _transform(future, pose, (0, 1), (), keep_padding=False)
    out[..., 2] = wrap_angle_tensor(future[..., 2] - pose[:, 2:3].to(future.dtype))
    return out


def recenter(features: FlowDriveFeatures, pose: torch.Tensor) -> FlowDriveFeatures:
    """Batched raw features re-expressed in the frames ``pose [B, 3]`` (module docstring for what moves)."""
    if not isinstance(features, FlowDriveFeatures) or not features.is_batched:
        raise ValueError("features: expected batched FlowDriveFeatures ([B, ...] on every field)")
    _check_pose(pose, features.batch_size)
    point = (0, 1)  # x, y come first in every feature layout
    values = features.as_dict()
    values["ego_current_state"] = _transform(features.ego_current_state, pose, point, _EGO_VECTORS, False)
    values["neighbor_agents_past"] = _transform(features.neighbor_agents_past, pose, point, _AGENT_VECTORS)
    values["static_objects"] = _transform(features.static_objects, pose, point, _STATIC_VECTORS)
    values["lanes"] = _transform(features.lanes, pose, point, _LANE_VECTORS)
    values["route_lanes"] = _transform(features.route_lanes, pose, point, _LANE_VECTORS)
    return FlowDriveFeatures(**values)
