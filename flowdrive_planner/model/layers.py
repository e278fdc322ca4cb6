"""Building blocks shared by the encoder and the decoder.

Parameter names and registration order follow the official modules (timm ``Mlp`` = fc1, act, drop, fc2, drop;
``nn.MultiheadAttention`` = in_proj_weight, in_proj_bias, out_proj), so that the positional EMA shadow lists of an
official checkpoint line up with ``module.parameters()``.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["DropPath", "Mlp", "MultiheadAttention", "allowed_keys", "modulate", "timestep_embedding"]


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
        return self.drop2(self.fc2(self.drop1(self.act(self.fc1(x)))))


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
        return x * x.new_empty(shape).bernoulli_(keep).div_(keep)


def allowed_keys(padding_mask: torch.Tensor) -> torch.Tensor:
    """Attention mask ``[B, 1, 1, N]`` (True = may be attended) from a padding mask ``[B, N]`` (True = padded).

    A row without any valid key would give NaN; such a sample attends to key 0 alone (its token is zero padding,
    exactly what the official network attends to there).
    """
    valid = ~padding_mask
    first = torch.zeros_like(valid)
    first[:, 0] = True
    valid = valid | (first & ~valid.any(dim=1, keepdim=True))
    return valid[:, None, None, :]


class MultiheadAttention(nn.Module):
    """Multi-head attention with ``nn.MultiheadAttention``'s parameters (batch first), on scaled-dot-product
    attention; the query and key/value projections are exposed so callers can cache key/value."""

    def __init__(self, dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.dim, self.heads, self.dropout = dim, heads, float(dropout)
        self.in_proj_weight = nn.Parameter(torch.empty(3 * dim, dim))  # rows: query, key, value
        self.in_proj_bias = nn.Parameter(torch.empty(3 * dim))
        self.out_proj = nn.Linear(dim, dim)
        nn.init.xavier_uniform_(self.in_proj_weight)
        nn.init.zeros_(self.in_proj_bias)

    def _heads(self, x: torch.Tensor, parts: int) -> torch.Tensor:
        """``[B, T, parts * D] -> [parts, B, H, T, D / H]``."""
        b, t, _ = x.shape
        return x.view(b, t, parts, self.heads, self.dim // self.heads).permute(2, 0, 3, 1, 4)

    def project_query(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, T, D] -> [B, H, T, D / H]``."""
        d = self.dim
        return self._heads(F.linear(x, self.in_proj_weight[:d], self.in_proj_bias[:d]), 1)[0]

    def project_key_value(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """``[B, N, D] -> (key, value)``, each ``[B, H, N, D / H]`` (contiguous, ready to cache)."""
        d = self.dim
        kv = self._heads(F.linear(x, self.in_proj_weight[d:], self.in_proj_bias[d:]), 2)
        return kv[0].contiguous(), kv[1].contiguous()

    def attend(
        self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, allowed: Optional[torch.Tensor] = None
    ) -> torch.Tensor:
        """Heads ``[B, H, T, d]`` x ``[B, H, N, d]`` -> output ``[B, T, D]`` (after ``out_proj``)."""
        out = F.scaled_dot_product_attention(
            q, k, v, attn_mask=allowed, dropout_p=self.dropout if self.training else 0.0
        )
        b, _, t, _ = out.shape
        return self.out_proj(out.transpose(1, 2).reshape(b, t, self.dim))

    def self_attention(self, x: torch.Tensor) -> torch.Tensor:
        """Unmasked self-attention ``[B, T, D] -> [B, T, D]`` with one fused input projection."""
        q, k, v = self._heads(F.linear(x, self.in_proj_weight, self.in_proj_bias), 3).unbind(0)
        return self.attend(q, k, v)

    def forward(
        self, query: torch.Tensor, key_value: torch.Tensor, allowed: Optional[torch.Tensor] = None
    ) -> torch.Tensor:
        """Attention of ``query [B, T, D]`` over ``key_value [B, N, D]`` (keys = values, as everywhere here)."""
        k, v = self.project_key_value(key_value)
        return self.attend(self.project_query(query), k, v, allowed)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """adaLN modulation ``x * (1 + scale) + shift`` for ``x [B, T, D]`` and ``shift, scale [B, D]``."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


def timestep_embedding(time: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding ``[B] -> [B, dim]``: cos half first, then sin, frequencies
    ``exp(-ln(max_period) * i / (dim / 2))``; ``time`` is the scaled flow time (official: integer step index)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=time.device) / half)
    args = time.to(torch.float32)[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
