"""The ego-trajectory DiT decoder: T + 1 pose tokens (current pose first), adaLN conditioned on the time embedding
plus the masked mean of the scene tokens, cross-attention to the scene tokens.

Two equivalent forward paths: :meth:`TrajectoryDecoder.forward` uses a :class:`DecoderCache` built once per scene
by :meth:`TrajectoryDecoder.prepare` (cross-attention keys/values at scene batch ``S``, candidates grouped per
scene), :meth:`TrajectoryDecoder.forward_uncached` recomputes everything from the tokens at full batch ``B``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple, cast

import torch
from torch import nn

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.layers import MultiheadAttention, allowed_keys, modulate, timestep_embedding

__all__ = ["DecoderCache", "DiTBlock", "FinalLayer", "TimestepEmbedder", "TrajectoryDecoder"]

KeyValue = Tuple[torch.Tensor, torch.Tensor]


@dataclass(frozen=True, eq=False)
class DecoderCache:
    """What stays constant across Euler steps of one planning step, at scene batch ``S``.

    ``cross_kv[i]`` = cross-attention (key, value) of block i, each ``[S, H, N, D / H]``; ``allowed`` =
    ``[S, 1, 1, N]`` bool attention mask; ``pooled`` = ``[S, D]`` masked mean of the scene tokens (plus the ego
    kinematics embedding when enabled), added to the time embedding to form the adaLN condition.
    """

    cross_kv: Tuple[KeyValue, ...]
    allowed: torch.Tensor
    pooled: torch.Tensor

    def map(self, function: Callable[[torch.Tensor], torch.Tensor]) -> DecoderCache:
        """Apply ``function(tensor) -> tensor`` to every tensor."""
        f = function
        return DecoderCache(tuple((f(k), f(v)) for k, v in self.cross_kv), f(self.allowed), f(self.pooled))


def masked_mean(tokens: torch.Tensor, padding: torch.Tensor) -> torch.Tensor:
    """Mean of ``tokens [B, N, D]`` over the non-padded entries (zero where none) -> ``[B, D]``."""
    valid = (~padding).unsqueeze(-1)
    return (tokens * valid).sum(dim=1) / valid.sum(dim=1).clamp(min=1)


class TimestepEmbedder(nn.Module):
    """Scaled flow time ``[B]`` -> sinusoidal features -> Linear, SiLU, Linear -> ``[B, D]``."""

    def __init__(self, hidden_dim: int, frequency_dim: int) -> None:
        super().__init__()
        self.frequency_dim = frequency_dim
        self.mlp = nn.Sequential(nn.Linear(frequency_dim, hidden_dim), nn.SiLU(), nn.Linear(hidden_dim, hidden_dim))

    def forward(self, time: torch.Tensor) -> torch.Tensor:
        return self.mlp(timestep_embedding(time, self.frequency_dim))


class DiTBlock(nn.Module):
    """adaLN self-attention and MLP, then cross-attention (officially without residual) and an unmodulated MLP."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d, hidden = config.hidden_dim, config.mlp_hidden_dim
        self.residual_cross = config.cross_attention_residual
        self.norm1 = nn.LayerNorm(d)
        self.attn = MultiheadAttention(d, config.num_heads, config.dropout)
        self.norm2 = nn.LayerNorm(d)
        self.mlp1 = nn.Sequential(nn.Linear(d, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, d))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 6 * d))
        self.norm3 = nn.LayerNorm(d)
        self.cross_attn = MultiheadAttention(d, config.num_heads, config.dropout)
        self.norm4 = nn.LayerNorm(d)
        self.mlp2 = nn.Sequential(nn.Linear(d, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, d))

    def _self_part(self, x: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        shift1, scale1, gate1, shift2, scale2, gate2 = self.adaLN_modulation(condition).chunk(6, dim=1)
        x = x + gate1.unsqueeze(1) * self.attn.self_attention(modulate(self.norm1(x), shift1, scale1))
        return x + gate2.unsqueeze(1) * self.mlp1(modulate(self.norm2(x), shift2, scale2))

    def _cross_part(self, x: torch.Tensor, attended: torch.Tensor) -> torch.Tensor:
        x = x + attended if self.residual_cross else attended
        return x + self.mlp2(self.norm4(x))

    def forward(
        self, x: torch.Tensor, condition: torch.Tensor, kv: KeyValue, allowed: torch.Tensor, repeats: int
    ) -> torch.Tensor:
        """``x [S * R, L, D]``, ``condition [S * R, D]``; ``kv``/``allowed`` at scene batch ``S``; the R
        candidates of a scene (consecutive rows) share one attention call with R * L queries."""
        x = self._self_part(x, condition)
        b, length, d = x.shape
        q = self.cross_attn.project_query(self.norm3(x).reshape(b // repeats, repeats * length, d))
        attended = self.cross_attn.attend(q, kv[0], kv[1], allowed).reshape(b, length, d)
        return self._cross_part(x, attended)

    def forward_uncached(
        self, x: torch.Tensor, condition: torch.Tensor, tokens: torch.Tensor, allowed: torch.Tensor
    ) -> torch.Tensor:
        """Reference path: ``x [B, L, D]`` attends to ``tokens [B, N, D]`` (keys/values recomputed)."""
        x = self._self_part(x, condition)
        return self._cross_part(x, self.cross_attn(self.norm3(x), tokens, allowed))


class FinalLayer(nn.Module):
    """adaLN (time embedding only) on LN(x), then LN, Linear(D, 4D), tanh-GELU, LN, Linear(4D, 4)."""

    def __init__(self, hidden_dim: int, output_dim: int) -> None:
        super().__init__()
        self.norm_final = nn.LayerNorm(hidden_dim)
        self.proj = nn.Sequential(
            nn.LayerNorm(hidden_dim),
            nn.Linear(hidden_dim, 4 * hidden_dim),
            nn.GELU(approximate="tanh"),
            nn.LayerNorm(4 * hidden_dim),
            nn.Linear(4 * hidden_dim, output_dim),
        )
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden_dim, 2 * hidden_dim))

    @property
    def output_linear(self) -> nn.Linear:
        """The last Linear (its sign distinguishes our velocity convention from the official one)."""
        return self.proj[4]  # type: ignore[return-value]

    def forward(self, x: torch.Tensor, time_embedding: torch.Tensor) -> torch.Tensor:
        shift, scale = self.adaLN_modulation(time_embedding).chunk(2, dim=1)
        return self.proj(modulate(self.norm_final(x), shift, scale))


class TrajectoryDecoder(nn.Module):
    """The DiT: pose tokens ``[B, T + 1, 4]`` + scaled time ``[B]`` + scene -> velocity ``[B, T + 1, 4]``."""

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
        pooled = masked_mean(tokens, padding)
        if self.ego_kinematics_emb is not None:
            if ego_kinematics is None:
                raise ValueError("TrajectoryDecoder.prepare: decoder_sees_ego_kinematics needs ego_kinematics [S, 4]")
            pooled = pooled + self.ego_kinematics_emb(ego_kinematics)
        kv = tuple(block.cross_attn.project_key_value(tokens) for block in self.dit_blocks)
        return DecoderCache(kv, allowed_keys(padding), pooled)

    def _embed(self, sample: torch.Tensor, time: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        x = self.preproj(sample) + self.pos_emb[:, : sample.shape[1]]
        return x, self.t_embedder(time)

    def forward(self, sample: torch.Tensor, time: torch.Tensor, cache: DecoderCache, repeats: int = 1) -> torch.Tensor:
        """``sample [S * R, L, 4]``, ``time [S * R]`` (already scaled), ``cache`` at scene batch ``S``."""
        x, time_embedding = self._embed(sample, time)
        pooled = cache.pooled if repeats == 1 else cache.pooled.repeat_interleave(repeats, dim=0)
        condition = time_embedding + pooled
        for block, kv in zip(self.dit_blocks, cache.cross_kv):
            x = block(x, condition, kv, cache.allowed, repeats)
        return self.final_layer(x, time_embedding)

    def forward_uncached(
        self,
        sample: torch.Tensor,
        time: torch.Tensor,
        tokens: torch.Tensor,
        padding: torch.Tensor,
        ego_kinematics: Optional[torch.Tensor] = None,
    ) -> torch.Tensor:
        """Reference path at full batch: ``tokens [B, N, D]``, ``padding [B, N]`` per row of ``sample``."""
        x, time_embedding = self._embed(sample, time)
        condition = time_embedding + masked_mean(tokens, padding)
        if self.ego_kinematics_emb is not None:
            if ego_kinematics is None:
                raise ValueError("TrajectoryDecoder.forward_uncached: decoder_sees_ego_kinematics needs ego_kinematics")
            condition = condition + self.ego_kinematics_emb(ego_kinematics)
        allowed = allowed_keys(padding)
        for block in self.dit_blocks:
            x = block.forward_uncached(x, condition, tokens, allowed)
        return self.final_layer(x, time_embedding)
