"""The per-element branches of the scene encoder: neighbours, static objects and lanes.

Every branch takes normalized features and returns ``(tokens [B, n, D], padding [B, n] bool, pose [B, n, 7])``:
padded elements (all feature channels zero) get a zero token, and ``pose`` is the 7-d input of the positional
embedding (x, y, cos, sin, one-hot of neighbour / static / lane). Only valid elements are computed.
"""

from __future__ import annotations

from typing import Tuple

import torch
from torch import nn

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.layers import Mlp

__all__ = ["AgentEncoder", "LaneEncoder", "MixerBlock", "StaticEncoder"]

BranchOutput = Tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def _type_pose(xy_heading: torch.Tensor, type_index: int) -> torch.Tensor:
    """``[..., 4]`` (x, y, cos, sin) -> ``[..., 7]`` with the one-hot token type appended."""
    one_hot = xy_heading.new_zeros((*xy_heading.shape[:-1], 3))
    one_hot[..., type_index] = 1.0
    return torch.cat([xy_heading, one_hot], dim=-1)


def _scatter_rows(rows: torch.Tensor, valid: torch.Tensor, shape: Tuple[int, int]) -> torch.Tensor:
    """Place ``rows [n_valid, D]`` at the True entries of ``valid [B * n]``; zeros elsewhere -> ``[B, n, D]``."""
    out = rows.new_zeros(valid.shape[0], rows.shape[-1])
    out[valid] = rows
    return out.view(shape[0], shape[1], -1)


class MixerBlock(nn.Module):
    """MLP-Mixer block on ``[n, tokens, channels]``: x += TokenMlp(LN(x)); x += ChannelMlp(LN(x))."""

    def __init__(self, token_dim: int, channel_dim: int, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(channel_dim)
        self.channels_mlp = Mlp(channel_dim, channel_dim, dropout=dropout)
        self.norm2 = nn.LayerNorm(channel_dim)
        self.tokens_mlp = Mlp(token_dim, token_dim, dropout=dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.tokens_mlp(self.norm1(x).transpose(1, 2)).transpose(1, 2)
        return x + self.channels_mlp(self.norm2(x))


class _MixerTrunk(nn.Module):
    """Channel projection, projection of the sequence axis to ``token_dim``, Mixer blocks, mean pooling:
    ``[n, L, C_in] -> [n, channel_dim]``. Subclasses register their extra layers before calling ``_build``."""

    def _build(self, config: ModelConfig, in_channels: int, length: int) -> None:
        c, t = config.mixer_channel_dim, config.mixer_token_dim
        self.channel_pre_project = Mlp(in_channels, c, c)
        self.token_pre_project = Mlp(length, t, t)
        self.blocks = nn.ModuleList(MixerBlock(t, c, config.dropout) for _ in range(config.encoder_depth))
        self.norm = nn.LayerNorm(c)
        self.emb_project = Mlp(c, config.hidden_dim, config.hidden_dim, dropout=config.dropout)

    def _pooled(self, x: torch.Tensor) -> torch.Tensor:
        x = self.channel_pre_project(x)
        x = self.token_pre_project(x.transpose(1, 2)).transpose(1, 2)
        for block in self.blocks:
            x = block(x)
        return x.mean(dim=1)


class AgentEncoder(_MixerTrunk):
    """Neighbour history ``[B, Na, H, 11]`` -> one token per agent.

    Input channels 0-7 (x, y, cos, sin, vx, vy, width, length) plus a per-frame validity flag (a frame is invalid
    when those 8 are all zero); the type one-hot (channels 8-10) of the last frame is embedded and added after
    pooling. An agent is padding when all frames are invalid.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.type_emb = nn.Linear(3, config.mixer_channel_dim)
        self._build(config, in_channels=8 + 1, length=config.history)

    def forward(self, agents: torch.Tensor) -> BranchOutput:
        b, n, _, _ = agents.shape
        agent_type = agents[:, :, -1, 8:11]
        states = agents[..., :8]
        pose = _type_pose(states[:, :, -1, :4], 0)
        frame_valid = (states != 0).any(dim=-1)  # [B, Na, H]
        padding = ~frame_valid.any(dim=-1)  # [B, Na]
        valid = ~padding.reshape(-1)
        x = torch.cat([states, frame_valid.unsqueeze(-1).to(states.dtype)], dim=-1).flatten(0, 1)[valid]
        x = self._pooled(x) + self.type_emb(agent_type.reshape(b * n, 3)[valid])
        return _scatter_rows(self.emb_project(self.norm(x)), valid, (b, n)), padding, pose


class StaticEncoder(nn.Module):
    """Static objects ``[B, Ns, 10]`` -> one token each (an MLP on all 10 channels; all-zero rows are padding)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.projection = Mlp(10, config.hidden_dim, config.hidden_dim, dropout=config.dropout)

    def forward(self, objects: torch.Tensor) -> BranchOutput:
        b, n, _ = objects.shape
        pose = _type_pose(objects[..., :4], 1)
        padding = ~(objects != 0).any(dim=-1)
        valid = ~padding.reshape(-1)
        tokens = self.projection(objects.reshape(b * n, -1)[valid])
        return _scatter_rows(tokens, valid, (b, n)), padding, pose


class LaneEncoder(_MixerTrunk):
    """Lanes ``[B, Nl, P, 12]`` -> one token per lane.

    Polyline channels 0-7 go through the Mixer; then the sum of the pooled vector, a speed-limit embedding
    (Linear of the normalized limit, or a learned vector where the lane has no limit), a Linear embedding of the
    traffic-light one-hot (channels 8-11 of point 0) and an embedding of ``lanes_is_route``.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        c = config.mixer_channel_dim
        self.mid_point = config.lane_points // 2  # the positional embedding reads this point
        self.speed_limit_emb = nn.Linear(1, c)
        self.unknown_speed_emb = nn.Embedding(1, c)
        self.traffic_emb = nn.Linear(4, c)
        self.is_route_emb = nn.Embedding(2, c)
        self._build(config, in_channels=8, length=config.lane_points)

    def forward(
        self, lanes: torch.Tensor, speed_limit: torch.Tensor, has_speed_limit: torch.Tensor, is_route: torch.Tensor
    ) -> BranchOutput:
        b, n, _, _ = lanes.shape
        traffic = lanes[:, :, 0, 8:12]
        polyline = lanes[..., :8]
        mid = polyline[:, :, self.mid_point]
        heading = torch.atan2(mid[..., 3], mid[..., 2])  # direction to the next point
        pose = _type_pose(torch.stack([mid[..., 0], mid[..., 1], heading.cos(), heading.sin()], dim=-1), 2)
        padding = ~(polyline != 0).any(dim=-1).any(dim=-1)
        valid = ~padding.reshape(-1)
        x = self._pooled(polyline.flatten(0, 1)[valid])
        limit = speed_limit.reshape(b * n, 1)[valid]
        has_limit = has_speed_limit.reshape(b * n, 1)[valid]
        speed = torch.where(has_limit, self.speed_limit_emb(limit), self.unknown_speed_emb.weight)
        route = self.is_route_emb(is_route.reshape(b * n)[valid])
        x = x + speed + self.traffic_emb(traffic.reshape(b * n, 4)[valid]) + route
        return _scatter_rows(self.emb_project(self.norm(x)), valid, (b, n)), padding, pose
