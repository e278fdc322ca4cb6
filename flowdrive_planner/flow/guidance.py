"""Moderated guidance (FlowDrive*): offsets injected into the noisy intermediate sample during Euler sampling.

Candidate ``s`` of ``K = F * M`` (``F`` longitudinal factors, ``M`` lateral offsets) uses factor
``f_s = longitudinal_factors[s // M]`` and lateral offset ``d_s = lateral_offsets_m[s % M]`` (the official order).
After the Euler update that reaches each injection time, point ``h = 1 .. H`` of the current sample ``x_t`` is
moved, in the (x, y) channels only, by::

    delta_h = beta(h) * (d_lat * n_h + d_lon * tau_h),        beta(h) = h / H
    d_lat   = a(v) * d_s / scale                              (normalized units; scale = 20 m per unit)
    d_lon   = (f_s - 1) * L,     L = |p_H - p_1|  (xy of the current noisy sample, normalized units)
    a(v)    = 1 - gain * clamp(|v_ego| / v_ref, 0, 1)         (speed attenuation; 1 when disabled)

``tau_h`` is the unit longitudinal direction and ``n_h`` its left normal (``tau`` rotated by +90 degrees):

- ``"ego_heading"`` (default, official, the only one the planning core uses): ``tau`` = the ego heading (cos, sin)
  of the normalized current pose, in the ego frame always (1, 0), so ``n`` = ego +y (left) for every point;
- ``"lane"``, when the caller passes ``lane_tangents``: ``tau_h`` per point, as tensors ``[B, H, 2]`` (per scene),
  ``[B * K, H, 2]`` (per candidate) or as a function ``x_t [N, H, D] -> [N, H, 2]`` evaluated at the injection;
  they are normalized to unit length here (a zero tangent gives no displacement at that point).

Offsets equal to 0 and factors equal to 1 give ``delta = 0`` exactly, so such guidance leaves the sample unchanged
bit for bit. The official model's speed factors are six 1.0s: five lateral offsets, each with six noises.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Literal, Optional, Tuple, Union

import torch

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.validation import check_fields, check_numbers, check_positive, check_probability

__all__ = ["GuidanceConfig", "GuidanceDirection", "LaneTangents", "ModeratedGuidance", "horizon_weights"]

GuidanceDirection = Literal["ego_heading", "lane"]
LaneTangents = Union[torch.Tensor, Callable[[torch.Tensor], torch.Tensor]]

_VX, _VY = 4, 5  # raw ego_current_state channels (m/s)
_COS, _SIN = 2, 3  # ego pose channels


@dataclass(frozen=True)
class GuidanceConfig:
    """The candidate set and injection rule of moderated guidance (units in the field comments).

    Attributes:
        lateral_offsets_m: lateral offsets ``d`` [m], positive = left; ``M`` values.
        longitudinal_factors: stretch factors ``f`` [-] (1 = none); ``F`` values. ``K = F * M``.
        injection_times: flow times in (0, 1] after whose Euler update the offsets are injected.
        speed_attenuation: scale lateral offsets by ``1 - gain * clamp(speed / v_ref, 0, 1)`` (official: on).
        attenuation_gain: ``gain`` [-], in [0, 1].
        attenuation_speed_mps: ``v_ref`` [m/s], > 0.
        position_scale_m: metres per normalized x/y unit (the state normalizer's std, 20 m).
    """

    lateral_offsets_m: Tuple[float, ...] = (0.0, 6.5, -6.5, 12.5, -12.5)
    longitudinal_factors: Tuple[float, ...] = (1.0,) * 6
    injection_times: Tuple[float, ...] = (0.5,)
    speed_attenuation: bool = True
    attenuation_gain: float = 0.3
    attenuation_speed_mps: float = 10.0
    position_scale_m: float = 20.0

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_numbers, ("lateral_offsets_m", "longitudinal_factors"), min_length=1)
        check_fields(self, check_numbers, ("injection_times",), increasing=True, above=0.0, at_most=1.0)
        check_probability("GuidanceConfig.attenuation_gain", self.attenuation_gain)
        check_fields(self, check_positive, ("attenuation_speed_mps", "position_scale_m"))

    @property
    def num_lateral(self) -> int:
        """``M``: offsets per group."""
        return len(self.lateral_offsets_m)

    @property
    def num_groups(self) -> int:
        """``F``: groups (one per longitudinal factor); in branching sampling one base noise per group."""
        return len(self.longitudinal_factors)

    @property
    def num_candidates(self) -> int:
        """``K = F * M``."""
        return self.num_groups * self.num_lateral

    def candidate_offsets(self) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
        """``(d_s [m], f_s)`` for ``s = 0 .. K-1``: ``f_s = factors[s // M]``, ``d_s = lateral[s % M]``."""
        m = self.num_lateral
        lateral = tuple(self.lateral_offsets_m[s % m] for s in range(self.num_candidates))
        factors = tuple(self.longitudinal_factors[s // m] for s in range(self.num_candidates))
        return lateral, factors

    def attenuation(self, ego_state: torch.Tensor) -> torch.Tensor:
        """``a(v) [B]`` from the RAW ``ego_current_state [B, 10]`` (speed = |(vx, vy)| in m/s)."""
        if ego_state.dim() != 2 or ego_state.shape[-1] <= _VY:
            raise ValueError(f"ego_state: expected shape [B, 10] (raw ego_current_state), got {list(ego_state.shape)}")
        if not self.speed_attenuation:
            return torch.ones(ego_state.shape[0], dtype=ego_state.dtype, device=ego_state.device)
        speed = torch.hypot(ego_state[:, _VX], ego_state[:, _VY])
        return 1.0 - self.attenuation_gain * (speed / self.attenuation_speed_mps).clamp(0.0, 1.0)


def horizon_weights(
    horizon: int, dtype: torch.dtype = torch.float32, device: Optional[torch.device] = None
) -> torch.Tensor:
    """``beta(h) = h / H`` for ``h = 1 .. H``: ``[H]``."""
    return torch.arange(1, horizon + 1, dtype=dtype, device=device) / horizon


def _unit_or_zero(vectors: torch.Tensor) -> torch.Tensor:
    norm = torch.linalg.vector_norm(vectors, dim=-1, keepdim=True)
    return torch.where(norm > 0, vectors / norm.clamp_min(torch.finfo(vectors.dtype).tiny), torch.zeros_like(vectors))


@dataclass(frozen=True, eq=False)
class ModeratedGuidance:
    """Guidance bound to ``N = B * K`` sample rows (row ``b * K + s`` is candidate ``s`` of scene ``b``).

    Build it with :meth:`for_candidates`; call it on a sample ``x_t [N, H, D]`` to get ``x_t + delta``.

    Attributes:
        lateral: ``d_lat [N]`` normalized lateral offsets (attenuation applied).
        stretch: ``f - 1 [N]``.
        heading: ``[N, 2]`` unit ego heading (used by ``"ego_heading"``).
        injection_times: flow times of the injections (read by the sampler).
        direction: ``"ego_heading"`` or ``"lane"``.
        lane_tangents: ``[N, H, 2]`` tensor or a function of ``x_t`` (``"lane"`` only).
    """

    lateral: torch.Tensor
    stretch: torch.Tensor
    heading: torch.Tensor
    injection_times: Tuple[float, ...]
    direction: GuidanceDirection = "ego_heading"
    lane_tangents: Optional[LaneTangents] = field(default=None)

    def __post_init__(self) -> None:
        n = self.lateral.shape[0]
        if self.lateral.dim() != 1 or self.stretch.shape != self.lateral.shape:
            raise ValueError(
                f"ModeratedGuidance.stretch: expected shape {list(self.lateral.shape)} like lateral [N], "
                f"got {list(self.stretch.shape)}"
            )
        if self.heading.shape != (n, 2):
            raise ValueError(f"ModeratedGuidance.heading: expected shape [{n}, 2], got {list(self.heading.shape)}")
        if self.direction == "lane" and self.lane_tangents is None:
            raise ValueError("ModeratedGuidance.lane_tangents: direction 'lane' needs tangents, got None")
        if isinstance(self.lane_tangents, torch.Tensor) and (
            self.lane_tangents.dim() != 3 or self.lane_tangents.shape[0] != n or self.lane_tangents.shape[-1] != 2
        ):
            raise ValueError(
                f"ModeratedGuidance.lane_tangents: expected shape [{n}, H, 2], got {list(self.lane_tangents.shape)}"
            )

    @classmethod
    def for_candidates(
        cls,
        config: GuidanceConfig,
        ego_state: torch.Tensor,
        ego_pose: torch.Tensor,
        lane_tangents: Optional[LaneTangents] = None,
    ) -> ModeratedGuidance:
        """Per-row guidance for ``B`` scenes times ``K = config.num_candidates`` candidates (sample-major).

        Args:
            config: the candidate set.
            ego_state: RAW ``ego_current_state [B, 10]`` (vx, vy in m/s at channels 4, 5).
            ego_pose: normalized current pose ``[B, 4]`` (x, y, cos, sin).
            lane_tangents: ``[B, H, 2]``, ``[B * K, H, 2]`` or a function ``x_t -> [N, H, 2]``: guide along these
                (direction ``"lane"``); None (default): along the ego heading (``"ego_heading"``).
        """
        if ego_pose.dim() != 2 or ego_pose.shape[-1] != 4 or ego_pose.shape[0] != ego_state.shape[0]:
            raise ValueError(f"ego_pose: expected shape [{ego_state.shape[0]}, 4], got {list(ego_pose.shape)}")
        k = config.num_candidates
        batch = ego_state.shape[0]
        dtype, device = ego_pose.dtype, ego_pose.device
        lateral_m, factors = config.candidate_offsets()
        lateral = torch.tensor(lateral_m, dtype=dtype, device=device) / config.position_scale_m  # [K]
        attenuation = config.attenuation(ego_state).to(dtype)  # [B]
        per_row_lateral = (attenuation[:, None] * lateral[None, :]).reshape(batch * k)
        stretch = (torch.tensor(factors, dtype=dtype, device=device) - 1.0).repeat(batch)
        heading = _unit_or_zero(ego_pose[:, _COS : _SIN + 1]).repeat_interleave(k, dim=0)
        tangents = lane_tangents
        per_scene = isinstance(tangents, torch.Tensor) and tangents.dim() == 3 and tangents.shape[0] == batch
        if per_scene and k > 1:
            tangents = tangents.repeat_interleave(k, dim=0)  # type: ignore[union-attr]
        direction: GuidanceDirection = "ego_heading" if lane_tangents is None else "lane"
        return cls(per_row_lateral, stretch, heading, config.injection_times, direction, tangents)

    @property
    def num_rows(self) -> int:
        """``N = B * K``."""
        return int(self.lateral.shape[0])

    def directions(self, x_t: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Unit longitudinal ``tau`` and left normal ``n``, each ``[N, H, 2]`` or ``[N, 1, 2]`` (broadcasting)."""
        if self.direction == "ego_heading":
            tau = self.heading[:, None, :].to(x_t.dtype)
        else:
            raw = self.lane_tangents(x_t) if callable(self.lane_tangents) else self.lane_tangents
            if not isinstance(raw, torch.Tensor) or raw.shape != (*x_t.shape[:2], 2):
                shape = list(raw.shape) if isinstance(raw, torch.Tensor) else type(raw).__name__
                raise ValueError(f"lane_tangents: expected shape {[*x_t.shape[:2], 2]}, got {shape}")
            tau = _unit_or_zero(raw.to(x_t.dtype))
        normal = torch.stack((-tau[..., 1], tau[..., 0]), dim=-1)
        return tau, normal

    def displacement(self, x_t: torch.Tensor) -> torch.Tensor:
        """``delta [N, H, D]``: ``beta(h) (d_lat n_h + d_lon tau_h)`` in (x, y), zero in the other channels."""
        if x_t.dim() != 3 or x_t.shape[0] != self.num_rows or x_t.shape[-1] < 2:
            raise ValueError(f"x_t: expected shape [{self.num_rows}, H, D>=2], got {list(x_t.shape)}")
        tau, normal = self.directions(x_t)
        points = x_t[..., :2]
        length = torch.linalg.vector_norm(points[:, -1] - points[:, 0], dim=-1)  # L [N]
        d_lon = self.stretch.to(x_t.dtype) * length
        d_lat = self.lateral.to(x_t.dtype)
        beta = horizon_weights(x_t.shape[1], x_t.dtype, x_t.device)
        planar = beta[None, :, None] * (d_lat[:, None, None] * normal + d_lon[:, None, None] * tau)
        rest = torch.zeros(*x_t.shape[:2], x_t.shape[-1] - 2, dtype=x_t.dtype, device=x_t.device)
        return torch.cat((planar, rest), dim=-1)

    def __call__(self, x_t: torch.Tensor) -> torch.Tensor:
        """``x_t + delta`` (a new tensor)."""
        return x_t + self.displacement(x_t)
