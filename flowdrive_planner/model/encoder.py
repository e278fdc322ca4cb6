"""The scene encoder: one token per neighbour, static object and lane, then self-attention fusion over all of them.

1. Three branches turn normalized features into tokens: MLP-Mixers over the neighbour history
   (:class:`AgentEncoder`) and over the lane polylines (:class:`LaneEncoder`), an MLP on each static object
   (:class:`StaticEncoder`). Padded elements (all feature channels zero) get a zero token; only valid elements
   are computed.
2. A positional embedding of (x, y, cos, sin, type one-hot) is added to the valid tokens.
3. :class:`FusionEncoder` runs self-attention blocks over the ``N = Na + Ns + Nl`` tokens (in that order).

Parameter names and registration order follow the official modules (timm ``Mlp`` = fc1, act, drop, fc2, drop), so
the positional EMA shadow lists of an official checkpoint line up with ``module.parameters()``.

Shapes: B batch, Na agents, H history frames, Ns static objects, Nl lanes, P points per lane, N = Na + Ns + Nl
tokens, D = hidden_dim, C = mixer_channel_dim, M = mixer_token_dim; Va, Vs, Vl = valid agents, static objects,
lanes of the whole batch; V = any of those, L = H or P.
"""

from __future__ import annotations

from typing import Optional, Tuple

import torch
from torch import nn

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.layers import MultiheadAttention, allowed_keys

__all__ = [
    "AgentEncoder",
    "DropPath",
    "FusionBlock",
    "FusionEncoder",
    "LaneEncoder",
    "MixerBlock",
    "Mlp",
    "SceneEncoder",
    "StaticEncoder",
]

BranchOutput = Tuple[torch.Tensor, torch.Tensor, torch.Tensor]
"""``(tokens [B, n, D], padding [B, n] bool, pose [B, n, 7])`` of one branch with ``n`` slots."""


class Mlp(nn.Module):
    """Two Linear layers with exact GELU and dropout after each: ``[..., in] -> [..., out]``."""

    def __init__(
        self, in_features: int, hidden_features: int, out_features: Optional[int] = None, dropout: float = 0.0
    ) -> None:
        super().__init__()
        self.fc1 = nn.Linear(in_features, hidden_features)
        self.act = nn.GELU()
        self.drop1 = nn.Dropout(dropout)
        self.fc2 = nn.Linear(hidden_features, out_features or in_features)
        self.drop2 = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.drop2(self.fc2(self.drop1(self.act(self.fc1(x)))))  # [..., out]


class DropPath(nn.Module):
    """Stochastic depth: in training, zero a whole sample's residual branch with probability ``p``, else scale by
    ``1 / (1 - p)``; identity in eval mode."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        keep = 1.0 - self.p
        shape = (x.shape[0],) + (1,) * (x.dim() - 1)
        return x * x.new_empty(shape).bernoulli_(keep).div_(keep)  # [B, ...]


def _type_pose(xy_heading: torch.Tensor, type_index: int) -> torch.Tensor:
    """``[B, n, 4]`` (x, y, cos, sin) -> ``[B, n, 7]`` with the one-hot token type appended."""
    one_hot = xy_heading.new_zeros((*xy_heading.shape[:-1], 3))  # [B, n, 3]
    one_hot[..., type_index] = 1.0
    return torch.cat([xy_heading, one_hot], dim=-1)  # [B, n, 7]


def _scatter_rows(rows: torch.Tensor, valid: torch.Tensor, shape: Tuple[int, int]) -> torch.Tensor:
    """Place ``rows [V, D]`` at the True entries of ``valid [B * n]``; zeros elsewhere -> ``[B, n, D]``."""
    out = rows.new_zeros(valid.shape[0], rows.shape[-1])  # [B * n, D]
    out[valid] = rows
    return out.view(shape[0], shape[1], -1)  # [B, n, D]


# --- 1. branches -------------------------------------------------------------------------------------------------
class MixerBlock(nn.Module):
    """MLP-Mixer block on ``[V, M, C]``: x += TokenMlp(LN(x)); x += ChannelMlp(LN(x))."""

    def __init__(self, token_dim: int, channel_dim: int, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(channel_dim)
        self.channels_mlp = Mlp(channel_dim, channel_dim, dropout=dropout)
        self.norm2 = nn.LayerNorm(channel_dim)
        self.tokens_mlp = Mlp(token_dim, token_dim, dropout=dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.tokens_mlp(self.norm1(x).transpose(1, 2)).transpose(1, 2)  # [V, M, C]
        return x + self.channels_mlp(self.norm2(x))  # [V, M, C]


class _MixerBranch(nn.Module):
    """The Mixer trunk shared by :class:`AgentEncoder` and :class:`LaneEncoder`; each registers these layers (in
    this order, after its own embeddings) through :meth:`_add_mixer`."""

    channel_pre_project: Mlp
    token_pre_project: Mlp
    blocks: nn.ModuleList
    norm: nn.LayerNorm
    emb_project: Mlp

    def _add_mixer(self, config: ModelConfig, in_channels: int, length: int) -> None:
        c, m = config.mixer_channel_dim, config.mixer_token_dim
        self.channel_pre_project = Mlp(in_channels, c, c)  # channels -> C
        self.token_pre_project = Mlp(length, m, m)  # the L frames / points -> M
        self.blocks = nn.ModuleList(MixerBlock(m, c, config.dropout) for _ in range(config.encoder_depth))
        self.norm = nn.LayerNorm(c)
        self.emb_project = Mlp(c, config.hidden_dim, config.hidden_dim, dropout=config.dropout)  # C -> D

    def _mix(self, x: torch.Tensor) -> torch.Tensor:
        """``[V, L, channels] -> [V, C]``: both projections, the Mixer blocks, mean over the M positions."""
        x = self.channel_pre_project(x)  # [V, L, C]
        x = self.token_pre_project(x.transpose(1, 2)).transpose(1, 2)  # [V, M, C]
        for block in self.blocks:
            x = block(x)  # [V, M, C]
        return x.mean(dim=1)  # [V, C]


class AgentEncoder(_MixerBranch):
    """Neighbour history ``[B, Na, H, 11]`` -> one token per agent.

    Input channels 0-7 (x, y, cos, sin, vx, vy, width, length) plus a per-frame validity flag (a frame is invalid
    when those 8 are all zero); the type one-hot (channels 8-10) of the last frame is embedded and added after
    pooling. An agent is padding when all frames are invalid.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.type_emb = nn.Linear(3, config.mixer_channel_dim)
        self._add_mixer(config, in_channels=8 + 1, length=config.history)

    def forward(self, agents: torch.Tensor) -> BranchOutput:
        b, n, _, _ = agents.shape
        agent_type = agents[:, :, -1, 8:11]  # [B, Na, 3]
        states = agents[..., :8]  # [B, Na, H, 8]
        pose = _type_pose(states[:, :, -1, :4], 0)  # [B, Na, 7]
        frame_valid = (states != 0).any(dim=-1)  # [B, Na, H]
        padding = ~frame_valid.any(dim=-1)  # [B, Na]
        valid = ~padding.reshape(-1)  # [B * Na]
        x = torch.cat([states, frame_valid.unsqueeze(-1).to(states.dtype)], dim=-1)  # [B, Na, H, 9]
        x = x.flatten(0, 1)[valid]  # [Va, H, 9]
        x = self._mix(x) + self.type_emb(agent_type.reshape(b * n, 3)[valid])  # [Va, C]
        tokens = self.emb_project(self.norm(x))  # [Va, D]
        return _scatter_rows(tokens, valid, (b, n)), padding, pose  # [B, Na, D], [B, Na], [B, Na, 7]


class StaticEncoder(nn.Module):
    """Static objects ``[B, Ns, 10]`` -> one token each (an MLP on all 10 channels; all-zero rows are padding)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.projection = Mlp(10, config.hidden_dim, config.hidden_dim, dropout=config.dropout)

    def forward(self, objects: torch.Tensor) -> BranchOutput:
        b, n, _ = objects.shape
        pose = _type_pose(objects[..., :4], 1)  # [B, Ns, 7]
        padding = ~(objects != 0).any(dim=-1)  # [B, Ns]
        valid = ~padding.reshape(-1)  # [B * Ns]
        tokens = self.projection(objects.reshape(b * n, -1)[valid])  # [Vs, D]
        return _scatter_rows(tokens, valid, (b, n)), padding, pose  # [B, Ns, D], [B, Ns], [B, Ns, 7]


class LaneEncoder(_MixerBranch):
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
        self._add_mixer(config, in_channels=8, length=config.lane_points)

    def forward(
        self, lanes: torch.Tensor, speed_limit: torch.Tensor, has_speed_limit: torch.Tensor, is_route: torch.Tensor
    ) -> BranchOutput:
        """``lanes [B, Nl, P, 12]``, ``speed_limit [B, Nl, 1]`` (normalized), ``has_speed_limit [B, Nl, 1]`` bool,
        ``is_route [B, Nl, 1]`` int."""
        b, n, _, _ = lanes.shape
        traffic = lanes[:, :, 0, 8:12]  # [B, Nl, 4]
        polyline = lanes[..., :8]  # [B, Nl, P, 8]
        mid = polyline[:, :, self.mid_point]  # [B, Nl, 8]
        heading = torch.atan2(mid[..., 3], mid[..., 2])  # [B, Nl], direction to the next point
        pose = torch.stack([mid[..., 0], mid[..., 1], heading.cos(), heading.sin()], dim=-1)  # [B, Nl, 4]
        pose = _type_pose(pose, 2)  # [B, Nl, 7]
        padding = ~(polyline != 0).any(dim=-1).any(dim=-1)  # [B, Nl]
        valid = ~padding.reshape(-1)  # [B * Nl]
        x = self._mix(polyline.flatten(0, 1)[valid])  # [Vl, C]
        limit = speed_limit.reshape(b * n, 1)[valid]  # [Vl, 1]
        has_limit = has_speed_limit.reshape(b * n, 1)[valid]  # [Vl, 1]
        speed = torch.where(has_limit, self.speed_limit_emb(limit), self.unknown_speed_emb.weight)  # [Vl, C]
        route = self.is_route_emb(is_route.reshape(b * n)[valid])  # [Vl, C]
        x = x + speed + self.traffic_emb(traffic.reshape(b * n, 4)[valid]) + route  # [Vl, C]
        tokens = self.emb_project(self.norm(x))  # [Vl, D]
        return _scatter_rows(tokens, valid, (b, n)), padding, pose  # [B, Nl, D], [B, Nl], [B, Nl, 7]


# --- 3. fusion ---------------------------------------------------------------------------------------------------
class FusionBlock(nn.Module):
    """Pre-norm transformer block whose attention LayerNorms the query only (keys/values are the raw tokens)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.hidden_dim
        self.norm1 = nn.LayerNorm(d)
        self.attn = MultiheadAttention(d, config.num_heads, config.dropout)
        self.drop_path = DropPath(config.drop_path)
        self.norm2 = nn.LayerNorm(d)
        self.mlp = Mlp(d, config.mlp_hidden_dim, d, dropout=config.dropout)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
        """``x [B, N, D]``, ``allowed [B, 1, 1, N]`` -> ``[B, N, D]``."""
        x = x + self.drop_path(self.attn(self.norm1(x), x, allowed))  # [B, N, D]
        return x + self.drop_path(self.mlp(self.norm2(x)))  # [B, N, D]


class FusionEncoder(nn.Module):
    """``encoder_depth`` fusion blocks and a final LayerNorm over ``[B, N, D]``."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(FusionBlock(config) for _ in range(config.encoder_depth))
        self.norm = nn.LayerNorm(config.hidden_dim)

    def forward(self, x: torch.Tensor, padding: torch.Tensor) -> torch.Tensor:
        """``x [B, N, D]``, ``padding [B, N]`` (True = padded) -> ``[B, N, D]``."""
        allowed = allowed_keys(padding)  # [B, 1, 1, N]
        for block in self.blocks:
            x = block(x, allowed)  # [B, N, D]
        return self.norm(x)  # [B, N, D]


class SceneEncoder(nn.Module):
    """Normalized :class:`FlowDriveFeatures` (batched) -> ``(tokens [B, N, D], padding [B, N] bool)``.

    Padded tokens are zero in the output; ``padding`` is True where a token is padding. With
    ``config.first_token_always_valid`` token 0 is reported (and attended) as valid even when empty, as in the
    official encoder.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.neighbor_encoder = AgentEncoder(config)
        self.static_encoder = StaticEncoder(config)
        self.lane_encoder = LaneEncoder(config)
        self.fusion = FusionEncoder(config)
        self.pos_emb = nn.Linear(7, config.hidden_dim)  # (x, y, cos, sin, type one-hot) -> D

    def forward(self, features: FlowDriveFeatures) -> Tuple[torch.Tensor, torch.Tensor]:
        # 1. one token per element
        agents, agent_pad, agent_pose = self.neighbor_encoder(features.neighbor_agents_past)  # [B, Na, D]
        statics, static_pad, static_pose = self.static_encoder(features.static_objects)  # [B, Ns, D]
        lanes, lane_pad, lane_pose = self.lane_encoder(
            features.lanes, features.lanes_speed_limit, features.lanes_has_speed_limit, features.lanes_is_route
        )  # [B, Nl, D]
        padding = torch.cat([agent_pad, static_pad, lane_pad], dim=1)  # [B, N]
        pose = torch.cat([agent_pose, static_pose, lane_pose], dim=1)  # [B, N, 7]
        # 2. the positional embedding, added to valid tokens only (before the token-0 rule, as officially)
        position = self.pos_emb(pose).masked_fill(padding.unsqueeze(-1), 0.0)  # [B, N, D]
        tokens = torch.cat([agents, statics, lanes], dim=1) + position  # [B, N, D]
        if self.config.first_token_always_valid:
            padding = torch.cat([torch.zeros_like(padding[:, :1]), padding[:, 1:]], dim=1)  # [B, N]
        # 3. fusion; padded outputs are zeroed
        encoded = self.fusion(tokens, padding)  # [B, N, D]
        return encoded.masked_fill(padding.unsqueeze(-1), 0.0), padding  # [B, N, D], [B, N]
