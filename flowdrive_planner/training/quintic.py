"""Quintic polynomials with position, velocity and acceleration boundary conditions (batched, closed form).

``p(t) = c0 + c1 t + c2 t^2 + c3 t^3 + c4 t^4 + c5 t^5`` on ``[0, T]`` with ``p, p', p''`` given at both ends::

    c0 = p0,  c1 = v0,  c2 = a0 / 2
    dp = p1 - (p0 + v0 T + a0 T^2 / 2),  dv = v1 - (v0 + a0 T),  da = a1 - a0
    c3 = (10 dp - 4 dv T + da T^2 / 2) / T^3
    c4 = (-15 dp + 7 dv T - da T^2) / T^4
    c5 = (6 dp - 3 dv T + da T^2 / 2) / T^5

A quintic is the minimum-jerk curve between the two states; any quintic is reproduced exactly from its own
boundary values.
"""

from __future__ import annotations

from typing import Tuple

import torch

__all__ = ["evaluate_quintic", "quintic_coefficients"]


def quintic_coefficients(
    p0: torch.Tensor,
    v0: torch.Tensor,
    a0: torch.Tensor,
    p1: torch.Tensor,
    v1: torch.Tensor,
    a1: torch.Tensor,
    duration: float,
) -> torch.Tensor:
    """Coefficients ``[..., 6]`` (``c0 ... c5``) from broadcastable boundary values at ``t = 0`` and ``t = duration``.

    Args:
        p0, v0, a0: value, first and second derivative at ``t = 0`` (e.g. m, m/s, m/s^2).
        p1, v1, a1: the same at ``t = duration``.
        duration: ``T > 0`` [s].
    """
    if not duration > 0:
        raise ValueError(f"duration: expected T > 0, got {duration}")
    t = float(duration)
    dp = p1 - (p0 + v0 * t + 0.5 * a0 * t**2)
    dv = v1 - (v0 + a0 * t)
    da = a1 - a0
    c3 = (10.0 * dp - 4.0 * dv * t + 0.5 * da * t**2) / t**3
    c4 = (-15.0 * dp + 7.0 * dv * t - da * t**2) / t**4
    c5 = (6.0 * dp - 3.0 * dv * t + 0.5 * da * t**2) / t**5
    p0, v0, a0, c3, c4, c5 = torch.broadcast_tensors(p0, v0, a0, c3, c4, c5)
    return torch.stack([p0, v0, 0.5 * a0, c3, c4, c5], dim=-1)


def evaluate_quintic(
    coefficients: torch.Tensor, times: torch.Tensor
) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Value, first and second derivative of ``coefficients [..., 6]`` at ``times [T]``: three ``[..., T]`` tensors."""
    if coefficients.shape[-1] != 6:
        raise ValueError(f"coefficients: expected shape [..., 6], got {list(coefficients.shape)}")
    if times.dim() != 1:
        raise ValueError(f"times: expected shape [T], got {list(times.shape)}")
    c = coefficients.unsqueeze(-2)  # [..., 1, 6]
    t = times.to(coefficients.dtype)
    powers = torch.stack([t**i for i in range(6)], dim=-1)  # [T, 6]: 1, t, ..., t^5
    value = (c * powers).sum(-1)
    first = sum(i * c[..., i] * powers[:, i - 1] for i in range(1, 6))
    second = sum(i * (i - 1) * c[..., i] * powers[:, i - 2] for i in range(2, 6))
    return value, first, second  # type: ignore[return-value]
