"""The ego-trajectory DiT decoder: T + 1 pose tokens (current pose first), adaLN conditioned on the time embedding
plus the masked mean of the scene tokens, cross-attention to the scene tokens.

The scene part is computed once per scene by :meth:`TrajectoryDecoder.prepare` (a :class:`DecoderCache`: the
cross-attention keys/values of every block and the pooled context, at scene batch ``S``) and reused by
:meth:`TrajectoryDecoder.forward` at every Euler step. Scene tokens padded in every scene of the batch are left out
of the keys (they get zero attention weight anyway): a planning scene has 12 to 51 valid tokens of 107, so its
cross-attention works on a third of the keys, and without a mask when none of the kept keys is padded. The ``K``
candidates of a scene are consecutive rows and share one cross-attention call, with ``K * (T + 1)`` queries against
that scene's keys.

Shapes: S scenes, K candidates per scene, B = S * K rows, T future steps, N scene tokens, D = hidden_dim,
F = time_frequency_dim, nh heads, dh = D / nh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple, cast

import torch
from torch import nn

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.layers import MultiheadAttention, TanhGELU, allowed_keys

__all__ = [
    "DecoderCache",
    "DiTBlock",
    "FinalLayer",
    "TimestepEmbedder",
    "TrajectoryDecoder",
    "kept_keys",
    "masked_mean",
    "modulate",
    "timestep_embedding",
]

KeyValue = Tuple[torch.Tensor, torch.Tensor]


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """adaLN modulation ``x * (1 + scale) + shift`` for ``x [B, T + 1, D]`` and ``shift, scale [B, D]``."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)  # [B, T + 1, D]


def timestep_embedding(time: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding ``[B] -> [B, dim]``: cos half first, then sin, frequencies
    ``exp(-ln(max_period) * i / (dim / 2))``; ``time`` is the scaled flow time (official: integer step index)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=time.device) / half)
    args = time.to(torch.float32)[:, None] * freqs[None]  # [B, dim / 2]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)  # [B, dim]


def masked_mean(tokens: torch.Tensor, padding: torch.Tensor) -> torch.Tensor:
    """Mean of ``tokens [S, N, D]`` over the non-padded entries (zero where none) -> ``[S, D]``."""
    valid = (~padding).unsqueeze(-1)  # [S, N, 1]
    return (tokens * valid).sum(dim=1) / valid.sum(dim=1).clamp(min=1)  # [S, D]


@dataclass(frozen=True, eq=False)
class DecoderCache:
    """What stays constant across Euler steps of one planning step, at scene batch ``S``.

    ``cross_kv[i]`` = cross-attention (key, value) of block i, each ``[S, nh, M, dh]`` over the ``M <= N`` scene
    tokens that are valid in at least one scene (at least one token); ``allowed`` = ``[S, 1, 1, M]`` bool attention
    mask over them, or None when every kept token is valid in every scene; ``pooled`` = ``[S, D]`` masked mean of
    the scene tokens (plus the ego kinematics embedding when enabled), added to the time embedding to form the adaLN
    condition.
    """

    cross_kv: Tuple[KeyValue, ...]
    allowed: Optional[torch.Tensor]
    pooled: torch.Tensor

    def map(self, function: Callable[[torch.Tensor], torch.Tensor]) -> DecoderCache:
        """Apply ``function(tensor) -> tensor`` to every tensor."""
        f = function
        allowed = None if self.allowed is None else f(self.allowed)
        return DecoderCache(tuple((f(k), f(v)) for k, v in self.cross_kv), allowed, f(self.pooled))


def kept_keys(tokens: torch.Tensor, padding: torch.Tensor) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
    """The cross-attention keys of ``tokens [S, N, D]`` (``padding [S, N]``, True = padded): the ``M`` tokens
    valid in at least one scene ``[S, M, D]`` and their mask ``[S, 1, 1, M]`` (None when none of them is padded).

    Leaving out a token padded in every scene changes no attention output: its weight is zero. Where no token is
    valid at all, token 0 is kept; a scene without any valid key attends to its first kept token, which is zero
    padding there, as :func:`allowed_keys` does on the full set.
    """
    keep = ~padding.all(dim=0)  # [N]
    if not bool(keep.any()):
        keep[0] = True
    if not bool(keep.all()):
        index = keep.nonzero().squeeze(1)  # [M]
        tokens, padding = tokens.index_select(1, index), padding.index_select(1, index)  # [S, M, D], [S, M]
    return tokens, (allowed_keys(padding) if bool(padding.any()) else None)


class TimestepEmbedder(nn.Module):
    """Scaled flow time ``[B]`` -> sinusoidal features -> Linear, SiLU, Linear -> ``[B, D]``."""

    def __init__(self, hidden_dim: int, frequency_dim: int) -> None:
        super().__init__()
        self.frequency_dim = frequency_dim
        self.mlp = nn.Sequential(nn.Linear(frequency_dim, hidden_dim), nn.SiLU(), nn.Linear(hidden_dim, hidden_dim))

    def forward(self, time: torch.Tensor) -> torch.Tensor:
        frequencies = timestep_embedding(time, self.frequency_dim)  # [B, F]
        return self.mlp(frequencies)  # [B, D]


class DiTBlock(nn.Module):
    """adaLN self-attention and MLP, then cross-attention (officially without residual) and an unmodulated MLP."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d, hidden = config.hidden_dim, config.mlp_hidden_dim
        self.residual_cross = config.cross_attention_residual
        self.norm1 = nn.LayerNorm(d)
        self.attn = MultiheadAttention(d, config.num_heads, config.dropout)
        self.norm2 = nn.LayerNorm(d)
        self.mlp1 = nn.Sequential(nn.Linear(d, hidden), TanhGELU(), nn.Linear(hidden, d))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 6 * d))
        self.norm3 = nn.LayerNorm(d)
        self.cross_attn = MultiheadAttention(d, config.num_heads, config.dropout)
        self.norm4 = nn.LayerNorm(d)
        self.mlp2 = nn.Sequential(nn.Linear(d, hidden), TanhGELU(), nn.Linear(hidden, d))

    def forward(
        self, x: torch.Tensor, condition: torch.Tensor, kv: KeyValue, allowed: Optional[torch.Tensor], repeats: int
    ) -> torch.Tensor:
        """``x [B, T + 1, D]``, ``condition [B, D]``; ``kv`` (each ``[S, nh, M, dh]``) and ``allowed
        [S, 1, 1, M]`` (or None: no mask) at scene batch ``S``; ``repeats`` = K -> ``[B, T + 1, D]``."""
        modulation = self.adaLN_modulation(condition)  # [B, 6 * D]
        shift1, scale1, gate1, shift2, scale2, gate2 = modulation.chunk(6, dim=1)  # 6 x [B, D]
        self_attended = self.attn.self_attention(modulate(self.norm1(x), shift1, scale1))  # [B, T + 1, D]
        x = x + gate1.unsqueeze(1) * self_attended  # [B, T + 1, D]
        x = x + gate2.unsqueeze(1) * self.mlp1(modulate(self.norm2(x), shift2, scale2))  # [B, T + 1, D]
        b, length, d = x.shape
        queries = self.norm3(x).reshape(b // repeats, repeats * length, d)  # [S, K * (T + 1), D]
        q = self.cross_attn.project_query(queries)  # [S, nh, K * (T + 1), dh]
        attended = self.cross_attn.attend(q, kv[0], kv[1], allowed).reshape(b, length, d)  # [B, T + 1, D]
        x = x + attended if self.residual_cross else attended  # [B, T + 1, D]
        return x + self.mlp2(self.norm4(x))  # [B, T + 1, D]


class FinalLayer(nn.Module):
    """adaLN (time embedding only) on LN(x), then LN, Linear(D, 4D), tanh-GELU, LN, Linear(4D, 4)."""

    def __init__(self, hidden_dim: int, output_dim: int) -> None:
        super().__init__()
        self.norm_final = nn.LayerNorm(hidden_dim)
        self.proj = nn.Sequential(
            nn.LayerNorm(hidden_dim),
            nn.Linear(hidden_dim, 4 * hidden_dim),
            TanhGELU(),
            nn.LayerNorm(4 * hidden_dim),
            nn.Linear(4 * hidden_dim, output_dim),
        )
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden_dim, 2 * hidden_dim))

    @property
    def output_linear(self) -> nn.Linear:
        """The last Linear (its sign distinguishes our velocity convention from the official one)."""
        return self.proj[4]  # type: ignore[return-value]

    def forward(self, x: torch.Tensor, time_embedding: torch.Tensor) -> torch.Tensor:
        """``x [B, T + 1, D]``, ``time_embedding [B, D]`` -> ``[B, T + 1, 4]``."""
        shift, scale = self.adaLN_modulation(time_embedding).chunk(2, dim=1)  # 2 x [B, D]
        return self.proj(modulate(self.norm_final(x), shift, scale))  # [B, T + 1, 4]


class TrajectoryDecoder(nn.Module):
    """The DiT: pose tokens ``[B, T + 1, 4]`` + scaled time ``[B]`` + scene cache -> velocity ``[B, T + 1, 4]``."""

    # parameters that the official network lacks (registered last, so the official ones keep their positions)
    EXTRA_PREFIXES = ("ego_kinematics_emb.",)

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.hidden_dim
        self.config = config
        self.pos_emb = nn.Parameter(torch.zeros(1, config.horizon + 1, d))  # learned per-token embedding
        self.preproj = nn.Sequential(nn.Linear(config.action_dim, 2 * d), nn.GELU(), nn.Linear(2 * d, d))
        self.t_embedder = TimestepEmbedder(d, config.time_frequency_dim)
        self.blocks = nn.ModuleList(DiTBlock(config) for _ in range(config.decoder_depth))
        self.final_layer = FinalLayer(d, config.action_dim)
        self.ego_kinematics_emb: Optional[nn.Linear] = None
        if config.decoder_sees_ego_kinematics:
            self.ego_kinematics_emb = nn.Linear(4, d)  # normalized (vx, vy, ax, ay) -> D, added to the condition

    @property
    def dit_blocks(self) -> List[DiTBlock]:
        """``self.blocks`` with their type."""
        return [cast(DiTBlock, block) for block in self.blocks]

    def prepare(
        self, tokens: torch.Tensor, padding: torch.Tensor, ego_kinematics: Optional[torch.Tensor] = None
    ) -> DecoderCache:
        """The per-scene cache from ``tokens [S, N, D]``, ``padding [S, N]`` and normalized ego
        ``(vx, vy, ax, ay) [S, 4]`` (read only with ``decoder_sees_ego_kinematics``)."""
        pooled = masked_mean(tokens, padding)  # [S, D]
        if self.ego_kinematics_emb is not None:
            if ego_kinematics is None:
                raise ValueError("TrajectoryDecoder.prepare: decoder_sees_ego_kinematics needs ego_kinematics [S, 4]")
            pooled = pooled + self.ego_kinematics_emb(ego_kinematics)  # [S, D]
        keys, allowed = kept_keys(tokens, padding)  # [S, M, D], [S, 1, 1, M] or None
        kv = tuple(block.cross_attn.project_key_value(keys) for block in self.dit_blocks)  # 2 x [S, nh, M, dh]
        return DecoderCache(kv, allowed, pooled)

    def forward(self, sample: torch.Tensor, time: torch.Tensor, cache: DecoderCache, repeats: int = 1) -> torch.Tensor:
        """``sample [B, T + 1, 4]``, ``time [B]`` (already scaled), ``cache`` at scene batch ``S``, ``repeats`` = K
        -> ``[B, T + 1, 4]``."""
        x = self.preproj(sample) + self.pos_emb[:, : sample.shape[1]]  # [B, T + 1, D]
        time_embedding = self.t_embedder(time)  # [B, D]
        pooled = cache.pooled if repeats == 1 else cache.pooled.repeat_interleave(repeats, dim=0)  # [B, D]
        condition = time_embedding + pooled  # [B, D]
        for block, kv in zip(self.dit_blocks, cache.cross_kv):
            x = block(x, condition, kv, cache.allowed, repeats)  # [B, T + 1, D]
        return self.final_layer(x, time_embedding)  # [B, T + 1, 4]
