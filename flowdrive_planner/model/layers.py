"""Attention, the one block that both the scene encoder and the DiT decoder use, and the decoder's tanh-GELU.

Parameter names follow ``nn.MultiheadAttention`` (``in_proj_weight``, ``in_proj_bias``, ``out_proj``), so the
positional EMA shadow lists of an official checkpoint line up with ``module.parameters()``.

Shapes: B batch, L query tokens, N key tokens, D width, nh heads, dh = D / nh.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["MultiheadAttention", "TanhGELU", "allowed_keys", "tanh_gelu"]

_GELU_LINEAR = 2.0 * math.sqrt(2.0 / math.pi)  # 2 sqrt(2 / pi)
_GELU_CUBIC = _GELU_LINEAR * 0.044715  # 2 sqrt(2 / pi) 0.044715


def tanh_gelu(x: torch.Tensor) -> torch.Tensor:
    """The tanh approximation of GELU, ``0.5 x (1 + tanh(sqrt(2 / pi) (x + 0.044715 x^3)))``, elementwise.

    Computed as the equal ``x * sigmoid(2 sqrt(2 / pi) x (1 + 0.044715 x^2))``: torch's CPU ``tanh`` (and with it
    ``F.gelu(approximate="tanh")``) is about four times slower than its ``sigmoid``, and the decoder MLPs spend a
    quarter of a FlowDrive* step there. The two forms agree to a few float32 ulps (``|diff| <= 5e-7`` for
    ``|x| <= 10``); gradients flow through the same formula.
    """
    inner = torch.square(x).mul_(_GELU_CUBIC).add_(_GELU_LINEAR).mul_(x)  # 2 sqrt(2/pi) (x + 0.044715 x^3)
    if torch.is_grad_enabled() and x.requires_grad:
        return x * torch.sigmoid(inner)  # out of place: autograd keeps the intermediates
    return inner.sigmoid_().mul_(x)


class TanhGELU(nn.Module):
    """``nn.GELU(approximate="tanh")`` computed by :func:`tanh_gelu` (no parameters; same state dict)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh_gelu(x)


def allowed_keys(padding_mask: torch.Tensor) -> torch.Tensor:
    """Attention mask ``[B, 1, 1, N]`` (True = may be attended) from a padding mask ``[B, N]`` (True = padded).

    A row without any valid key would give NaN; such a sample attends to key 0 alone (its token is zero padding,
    exactly what the official network attends to there).
    """
    valid = ~padding_mask  # [B, N]
    first = torch.zeros_like(valid)  # [B, N]
    first[:, 0] = True
    valid = valid | (first & ~valid.any(dim=1, keepdim=True))  # [B, N]
    return valid[:, None, None, :]  # [B, 1, 1, N]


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
        """``[B, L, parts * D] -> [parts, B, nh, L, dh]``."""
        b, length, _ = x.shape
        return x.view(b, length, parts, self.heads, self.dim // self.heads).permute(2, 0, 3, 1, 4)

    def project_query(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, L, D] -> [B, nh, L, dh]``."""
        d = self.dim
        query = F.linear(x, self.in_proj_weight[:d], self.in_proj_bias[:d])  # [B, L, D]
        return self._heads(query, 1)[0]  # [B, nh, L, dh]

    def project_key_value(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """``[B, N, D] -> (key, value)``, each ``[B, nh, N, dh]`` (contiguous, ready to cache)."""
        d = self.dim
        kv = self._heads(F.linear(x, self.in_proj_weight[d:], self.in_proj_bias[d:]), 2)  # [2, B, nh, N, dh]
        return kv[0].contiguous(), kv[1].contiguous()  # 2 x [B, nh, N, dh]

    def attend(
        self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, allowed: Optional[torch.Tensor] = None
    ) -> torch.Tensor:
        """Heads ``q [B, nh, L, dh]``, ``k, v [B, nh, N, dh]``, mask ``[B, 1, 1, N]`` -> ``[B, L, D]``
        (after ``out_proj``)."""
        dropout = self.dropout if self.training else 0.0
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed, dropout_p=dropout)  # [B, nh, L, dh]
        b, _, length, _ = out.shape
        return self.out_proj(out.transpose(1, 2).reshape(b, length, self.dim))  # [B, L, D]

    def self_attention(self, x: torch.Tensor) -> torch.Tensor:
        """Unmasked self-attention ``[B, L, D] -> [B, L, D]`` with one fused input projection."""
        qkv = self._heads(F.linear(x, self.in_proj_weight, self.in_proj_bias), 3)  # [3, B, nh, L, dh]
        q, k, v = qkv.unbind(0)  # 3 x [B, nh, L, dh]
        return self.attend(q, k, v)  # [B, L, D]

    def forward(
        self, query: torch.Tensor, key_value: torch.Tensor, allowed: Optional[torch.Tensor] = None
    ) -> torch.Tensor:
        """Attention of ``query [B, L, D]`` over ``key_value [B, N, D]`` (keys = values, as everywhere here)."""
        k, v = self.project_key_value(key_value)  # 2 x [B, nh, N, dh]
        return self.attend(self.project_query(query), k, v, allowed)  # [B, L, D]
