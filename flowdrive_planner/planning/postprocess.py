"""Post-processing of sampled candidates: smoothing, acceleration bounds, speed limit, headings from the motion.

All functions work on ``torch`` tensors of any floating dtype and device, batched over leading dimensions (``[...]``
is typically ``[K]`` candidates). Nothing reads a value back to the host; the only Python loop runs over the ``T``
segments of the speed recurrence (pure tensor ops, the same for every candidate). Use float64 for the exact bounds
(float32 positions tens of metres away carry ~1e-5 m/s of rounding in segment speeds).

Poses are ``(x [m], y [m], heading [rad])`` in the ego rear-axle frame, row ``t`` at time ``(t + 1) * dt`` (the
current pose ``(0, 0, 0)`` at time 0 is implicit). The steps, in order (``docs/planning.md`` has the equations):

1. **Smoothing** (:func:`smooth_poses`): the current pose is prepended; ``passes`` times, every interior point
   ``1 .. T-1`` becomes ``0.25 prev + 0.5 self + 0.25 next`` in (x, y) and the circular mean of its 3-window in
   heading. The first pose stays the current pose and the last point is left unchanged, as in the official code.
2. **Speed profile** (:func:`bound_speed_profile`): segment speeds ``v_t = |p_{t+1} - p_t| / dt`` are limited by
   one forward recurrence from the current speed: ``a_min <= (u_t - u_{t-1}) / dt <= a_max``, ``u_t >= 0`` and
   ``u_t <= max(limit, u_{t-1} + a_min dt)`` (the speed limit, unless braking at ``a_min`` cannot reach it yet).
   The first segment's velocity vector may also differ from the ego velocity by at most ``a_vec dt`` (official).
3. **Positions** (:func:`enforce_speed_bounds`): a corrected segment keeps its direction and gets the length
   ``u_t dt``; later segments keep their vectors, i.e. every later point is shifted by the same translation (the
   official semantics) -- without any coupling between candidates, so a candidate that needs no correction is
   returned unchanged and a stationary candidate stays stationary (no 0.1 m/s creep).
4. **Headings** (:func:`headings_from_motion`): recomputed from the corrected positions where ego moves, held
   where it is (nearly) stopped.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import torch

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.validation import check_fields, check_int, check_non_negative, check_number, check_positive

__all__ = [
    "PostprocessConfig",
    "Postprocessor",
    "bound_speed_profile",
    "enforce_speed_bounds",
    "headings_from_motion",
    "postprocess_candidates",
    "segment_speeds",
    "smooth_poses",
]

SpeedLimit = Union[None, float, torch.Tensor]


@dataclass(frozen=True)
class PostprocessConfig:
    """Post-processing settings (one YAML node; units in the comments)."""

    smoothing_passes: int = 4  # 3-point smoothing passes (official preset "strong": 4); 0 disables
    max_acceleration_mps2: float = 2.2  # [m/s^2] a_max, bound on the speed increase per step / dt
    min_acceleration_mps2: float = -3.8  # [m/s^2] a_min (< 0), bound on the speed decrease per step / dt
    first_step_max_velocity_change_mps2: Optional[float] = 3.8  # [m/s^2] a_vec, first segment vs ego velocity
    enforce_speed_limit: bool = True  # cap segment speeds at the lane's speed limit
    recompute_headings: bool = True  # headings from the corrected positions (official: smoothed network headings)
    heading_min_speed_mps: float = 0.5  # [m/s] slower points hold the previous heading
    dt_s: float = 0.1  # [s] time between poses
    min_segment_m: float = 1e-6  # [m] shorter segments have no direction of their own (the pose heading is used)

    def __post_init__(self) -> None:
        check_types(self)
        check_int("PostprocessConfig.smoothing_passes", self.smoothing_passes, minimum=0)
        check_fields(self, check_non_negative, ("max_acceleration_mps2", "heading_min_speed_mps"))
        check_number("PostprocessConfig.min_acceleration_mps2", self.min_acceleration_mps2, at_most=0.0)
        check_fields(self, check_positive, ("dt_s", "min_segment_m"))
        if self.first_step_max_velocity_change_mps2 is not None:
            check_positive(
                "PostprocessConfig.first_step_max_velocity_change_mps2", self.first_step_max_velocity_change_mps2
            )

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> PostprocessConfig:
        """Build from a plain mapping (a YAML node); unknown keys are an error."""
        return from_mapping(cls, values)

    def to_dict(self) -> Dict[str, Any]:
        """Plain mapping that :meth:`from_dict` turns back into this config."""
        return to_mapping(self)


def _check_poses(name: str, poses: torch.Tensor, min_steps: int = 1) -> None:
    if not isinstance(poses, torch.Tensor) or poses.dim() < 2 or poses.shape[-1] != 3:
        shape = list(poses.shape) if isinstance(poses, torch.Tensor) else type(poses).__name__
        raise ValueError(f"{name}: expected a tensor of shape [..., T, 3] (x, y, heading), got {shape}")
    if not poses.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor, got {poses.dtype}")
    if poses.shape[-2] < min_steps:
        raise ValueError(f"{name}: expected at least {min_steps} poses along T, got shape {list(poses.shape)}")


def _with_origin(poses: torch.Tensor) -> torch.Tensor:
    """``[..., T, 3] -> [..., T+1, 3]`` with the current pose ``(0, 0, 0)`` as row 0."""
    origin = torch.zeros_like(poses[..., :1, :])
    return torch.cat([origin, poses], dim=-2)


def smooth_poses(poses: torch.Tensor, passes: int = 4) -> torch.Tensor:
    """3-point smoothing of poses ``[..., N, 3]`` whose row 0 is the current pose (kept fixed).

    Each pass replaces the interior rows ``1 .. N-2`` (all at once, from the previous pass): positions by
    ``0.25 prev + 0.5 self + 0.25 next``, headings by ``atan2(sum sin, sum cos)`` over ``(prev, self, next)``. The
    first and the last row are unchanged.
    """
    _check_poses("poses", poses)
    if passes < 0:
        raise ValueError(f"passes: expected an int >= 0, got {passes}")
    if poses.shape[-2] < 3 or passes == 0:
        return poses.clone()
    result = poses
    for _ in range(passes):
        xy = result[..., :2]
        inner_xy = 0.25 * xy[..., :-2, :] + 0.5 * xy[..., 1:-1, :] + 0.25 * xy[..., 2:, :]
        heading = result[..., 2]
        cos, sin = torch.cos(heading), torch.sin(heading)
        window_cos = cos[..., :-2] + cos[..., 1:-1] + cos[..., 2:]
        window_sin = sin[..., :-2] + sin[..., 1:-1] + sin[..., 2:]
        inner = torch.cat([inner_xy, torch.atan2(window_sin, window_cos)[..., None]], dim=-1)
        result = torch.cat([result[..., :1, :], inner, result[..., -1:, :]], dim=-2)
    return result


def segment_speeds(positions: torch.Tensor, dt: float) -> torch.Tensor:
    """Speeds ``[..., N-1]`` [m/s] of the segments of positions ``[..., N, 2]`` [m] sampled every ``dt`` [s]."""
    return torch.linalg.vector_norm(positions[..., 1:, :] - positions[..., :-1, :], dim=-1) / dt


def _broadcast(value: Union[float, torch.Tensor], like: torch.Tensor) -> torch.Tensor:
    """``value`` as a tensor of ``like``'s batch shape ``[...]`` (``like`` is ``[..., T]``)."""
    tensor = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return torch.broadcast_to(tensor, like.shape[:-1])


def bound_speed_profile(
    speeds: torch.Tensor,
    initial_speed: Union[float, torch.Tensor],
    speed_limit_mps: SpeedLimit = None,
    config: PostprocessConfig = PostprocessConfig(),
) -> torch.Tensor:
    """Bounded segment speeds ``u [..., T]`` [m/s] from the raw ``speeds [..., T]``, by one forward recurrence.

    With ``u_{-1} = initial_speed`` (the current ego speed) and ``lo_t = max(u_{t-1} + a_min dt, 0)``::

        u_t = min(clip(v_t, lo_t, u_{t-1} + a_max dt), max(limit, lo_t))

    so every step satisfies the acceleration bounds, speeds are >= 0, and speeds never exceed the limit once ego
    is at or below it (starting above it, ego brakes at ``a_min`` until it is not). A profile that satisfies all
    bounds is returned unchanged. ``speed_limit_mps``: None (no limit), a float or a tensor of batch shape.
    """
    if speeds.dim() < 1:
        raise ValueError(f"speeds: expected shape [..., T], got {list(speeds.shape)}")
    dt = config.dt_s
    rise, fall = config.max_acceleration_mps2 * dt, config.min_acceleration_mps2 * dt
    previous = _broadcast(initial_speed, speeds)
    limit = None
    if speed_limit_mps is not None and config.enforce_speed_limit:
        limit = _broadcast(speed_limit_mps, speeds)
    bounded = []
    for step in range(speeds.shape[-1]):
        low = torch.clamp(previous + fall, min=0.0)
        value = torch.minimum(torch.maximum(speeds[..., step], low), previous + rise)
        if limit is not None:
            value = torch.minimum(value, torch.maximum(limit, low))
        bounded.append(value)
        previous = value
    return torch.stack(bounded, dim=-1)


def _unit_or_fallback(vectors: torch.Tensor, min_norm: float, fallback: torch.Tensor) -> torch.Tensor:
    """Unit vectors ``[..., 2]``; where the norm is below ``min_norm``, ``fallback`` (already unit)."""
    norm = torch.linalg.vector_norm(vectors, dim=-1, keepdim=True)
    return torch.where(norm > min_norm, vectors / norm.clamp_min(min_norm), fallback)


def _first_step_velocity(
    segment: torch.Tensor, ego_velocity: torch.Tensor, config: PostprocessConfig
) -> Tuple[torch.Tensor, torch.Tensor]:
    """Velocity ``[..., 2]`` of the first segment, moved to within ``a_vec dt`` of the ego velocity (official),
    and whether it was moved ``[...]``."""
    velocity = segment / config.dt_s
    if config.first_step_max_velocity_change_mps2 is None:
        return velocity, torch.zeros_like(velocity[..., 0], dtype=torch.bool)
    budget = config.first_step_max_velocity_change_mps2 * config.dt_s
    change = velocity - ego_velocity
    norm = torch.linalg.vector_norm(change, dim=-1, keepdim=True)
    violated = norm > budget
    limited = ego_velocity + change * (budget / norm.clamp_min(budget))
    return torch.where(violated, limited, velocity), violated[..., 0]


def enforce_speed_bounds(
    poses: torch.Tensor,
    ego_velocity: torch.Tensor,
    speed_limit_mps: SpeedLimit = None,
    config: PostprocessConfig = PostprocessConfig(),
) -> torch.Tensor:
    """Positions of ``poses [..., T, 3]`` corrected to the bounded speed profile (headings untouched).

    ``ego_velocity`` ``[..., 2]`` or ``[2]`` [m/s] is the current rear-axle velocity in the ego frame. A corrected
    segment keeps its direction (the first one may turn towards the ego velocity; a segment shorter than
    ``min_segment_m`` takes the direction of its end pose's heading) and gets the bounded length; uncorrected
    segments keep their vectors exactly.
    """
    _check_poses("poses", poses)
    ego_velocity = torch.as_tensor(ego_velocity, dtype=poses.dtype, device=poses.device)
    if ego_velocity.shape[-1:] != (2,):
        raise ValueError(f"ego_velocity: expected shape [..., 2] (vx, vy) [m/s], got {list(ego_velocity.shape)}")
    ego_velocity = torch.broadcast_to(ego_velocity, (*poses.shape[:-2], 2))
    positions = _with_origin(poses)[..., :2]
    segments = positions[..., 1:, :] - positions[..., :-1, :]  # [..., T, 2]
    heading = poses[..., 2]
    heading_direction = torch.stack([torch.cos(heading), torch.sin(heading)], dim=-1)
    first_velocity, first_changed = _first_step_velocity(segments[..., 0, :], ego_velocity, config)
    velocities = torch.cat([first_velocity[..., None, :], segments[..., 1:, :] / config.dt_s], dim=-2)
    raw_speeds = torch.linalg.vector_norm(velocities, dim=-1)
    initial_speed = torch.linalg.vector_norm(ego_velocity, dim=-1)
    bounded = bound_speed_profile(raw_speeds, initial_speed, speed_limit_mps, config)
    changed = bounded != raw_speeds
    changed = torch.cat([changed[..., :1] | first_changed[..., None], changed[..., 1:]], dim=-1)
    directions = _unit_or_fallback(velocities, config.min_segment_m / config.dt_s, heading_direction)
    corrected = directions * (bounded * config.dt_s)[..., None]
    new_segments = torch.where(changed[..., None], corrected, segments)
    new_positions = torch.cumsum(new_segments, dim=-2)
    return torch.cat([new_positions, poses[..., 2:]], dim=-1)


def headings_from_motion(
    poses: torch.Tensor, reference_headings: torch.Tensor, config: PostprocessConfig = PostprocessConfig()
) -> torch.Tensor:
    """Headings ``[..., T]`` [rad] along the positions of ``poses [..., T, 3]`` (after the current pose).

    Point ``t`` takes the direction of its central difference (second-order one-sided at the last point). Where
    that local speed is below ``heading_min_speed_mps`` the previous heading is held (a car does not turn in
    place), starting from the current heading 0. A direction more than 90 degrees away from
    ``reference_headings [..., T]`` (the network's smoothed heading) is read as reversing and flipped by pi.
    """
    _check_poses("poses", poses)
    positions = _with_origin(poses)[..., :2]  # [..., T+1, 2]
    count = positions.shape[-2]
    dt = config.dt_s
    if count < 3:
        difference = positions[..., 1:, :] - positions[..., :-1, :]
        scale = dt
    else:
        central = positions[..., 2:, :] - positions[..., :-2, :]
        last = 1.5 * positions[..., -1, :] - 2.0 * positions[..., -2, :] + 0.5 * positions[..., -3, :]
        difference = torch.cat([central, 2.0 * last[..., None, :]], dim=-2)
        scale = 2.0 * dt
    speed = torch.linalg.vector_norm(difference, dim=-1) / scale  # [..., T]
    direction = torch.atan2(difference[..., 1], difference[..., 0])
    offset = torch.remainder(direction - reference_headings + math.pi, 2.0 * math.pi) - math.pi
    direction = torch.where(offset.abs() > 0.5 * math.pi, direction + math.pi, direction)
    direction = torch.remainder(direction + math.pi, 2.0 * math.pi) - math.pi
    moving = speed >= config.heading_min_speed_mps
    # Forward fill over [current, 1 .. T]: index of the latest moving point (0 = the current pose, heading 0).
    padded = torch.cat([torch.zeros_like(direction[..., :1]), direction], dim=-1)
    valid = torch.cat([torch.ones_like(moving[..., :1]), moving], dim=-1)
    steps = torch.arange(count, device=poses.device).expand(valid.shape)
    source = torch.cummax(torch.where(valid, steps, torch.zeros_like(steps)), dim=-1).values
    return torch.gather(padded, -1, source)[..., 1:]


def postprocess_candidates(
    local_poses: torch.Tensor,
    ego_velocity: torch.Tensor,
    speed_limit_mps: SpeedLimit = None,
    config: PostprocessConfig = PostprocessConfig(),
) -> torch.Tensor:
    """The whole post-processing of candidates ``[..., T, 3]`` (ego frame) -> ``[..., T, 3]`` (module docstring).

    Args:
        local_poses: sampled poses after the current one, ``(x [m], y [m], heading [rad])``, every ``dt_s``.
        ego_velocity: current rear-axle velocity ``[2]`` or ``[..., 2]`` in the ego frame [m/s].
        speed_limit_mps: speed limit [m/s] (float or a tensor of batch shape), or None for none.
        config: the settings.
    """
    _check_poses("local_poses", local_poses)
    smoothed = smooth_poses(_with_origin(local_poses), config.smoothing_passes)[..., 1:, :]
    bounded = enforce_speed_bounds(smoothed, ego_velocity, speed_limit_mps, config)
    if not config.recompute_headings:
        return bounded
    headings = headings_from_motion(bounded, smoothed[..., 2], config)
    return torch.cat([bounded[..., :2], headings[..., None]], dim=-1)


@dataclass(frozen=True)
class Postprocessor:
    """Recipe step 4 as an injectable component: ``Postprocessor(config)(local_poses, ego_velocity, limit)``."""

    config: PostprocessConfig = dataclasses.field(default_factory=PostprocessConfig)

    def __call__(
        self, local_poses: torch.Tensor, ego_velocity: torch.Tensor, speed_limit_mps: SpeedLimit = None
    ) -> torch.Tensor:
        """See :func:`postprocess_candidates`."""
        return postprocess_candidates(local_poses, ego_velocity, speed_limit_mps, self.config)
