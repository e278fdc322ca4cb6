"""Ego-state augmentation for training (the official StatePerturbation; reference §1.8), batched on the device.

For each sample of a raw (un-normalized) batch:

1. **Select**: ``u < probability`` (u uniform, default 0.8) and ``|vx| >= min_speed_mps`` (2 m/s), and a non-zero
   noise draw (so zero bounds or probability 0 give the identity exactly).
2. **Perturb** the ego state ``(x, y, yaw, vx, vy, ax, ay, steering, yaw_rate)`` by noise within ``[low, high]``
   (official: x 0, y +-0.75 m, yaw +-0.35 rad, vx +-1 m/s, vy +-0.5 m/s, ax +-0.2 m/s^2, ay +-0.1 m/s^2, steering
   and yaw rate 0); clamp ``vx >= 0``, yaw rate to +-0.85 rad/s and recompute the steering angle
   ``atan(yaw_rate * wheel_base / |vx|)`` (0 below 0.2 m/s), clipped to +-2 pi / 3.
3. **Refit** the first ``refit_steps`` (20: t = 0.1 ... 2.0 s) future poses by a quintic in x(t), y(t) from the
   perturbed state at t = 0 to future pose ``refit_steps`` (t = 2.1 s). Start: the perturbed position, speed
   ``|(vx, vy)|``, heading = direction from the perturbed position to future pose ``heading_target_step`` (10,
   t = 1.1 s), tangential acceleration and the yaw rate (normal acceleration ``speed * yaw_rate``). End: that pose's
   position; velocity and acceleration vectors by second-order backward differences of poses 18-20 (exact for
   motion quadratic in time; the official code composes them from finite-difference speed, acceleration and yaw
   rate along the logged heading). Refit headings follow the curve's velocity direction (the logged heading where
   it stands still). Later poses are unchanged.
4. **Re-centre** every sample (augmented or not) in its perturbed ego frame (:mod:`.recenter`): the ego state
   becomes (0, 0, 1, 0, rotated velocities/accelerations, steering, yaw rate); padding rows stay zero.

Deviation (``signed_acceleration=True``, default): the start's tangential acceleration is the signed ``ax``; the
official code uses ``|(ax, ay)|`` (``signed_acceleration=False``), which refits a braking ego as accelerating.

Random draws (per call generator, on its device, then moved): ``u [B]``, then the noise ``[B, 9]``; the number of
draws never depends on the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Optional, Tuple

import torch

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.features.layout import EgoChannel, FlowDriveFeatures
from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.training.quintic import evaluate_quintic, quintic_coefficients
from flowdrive_planner.training.recenter import recenter, recenter_future, wrap_angle_tensor
from flowdrive_planner.validation import check_fields, check_int, check_numbers, check_positive, check_probability

__all__ = [
    "STATE_NAMES",
    "AugmentationConfig",
    "AugmentedBatch",
    "NoiseMode",
    "augment",
    "perturb_ego_state",
    "refit_future",
]

NoiseMode = Literal["uniform", "truncated_gaussian"]
STATE_NAMES = ("x", "y", "yaw", "vx", "vy", "ax", "ay", "steering", "yaw_rate")
_X, _Y, _YAW, _VX, _VY, _AX, _AY, _STEER, _YAW_RATE = range(9)


@dataclass(frozen=True)
class AugmentationConfig:
    """Settings of :func:`augment` (defaults: the official ones, except ``signed_acceleration``)."""

    enabled: bool = True  # False: the trainer skips augmentation (and the re-centring, an identity then)
    probability: float = 0.8  # [-] chance that an eligible sample is perturbed
    min_speed_mps: float = 2.0  # [m/s] only samples with |vx| >= this are eligible
    low: Tuple[float, ...] = (0.0, -0.75, -0.35, -1.0, -0.5, -0.2, -0.1, 0.0, 0.0)  # noise bounds, STATE_NAMES order
    high: Tuple[float, ...] = (0.0, 0.75, 0.35, 1.0, 0.5, 0.2, 0.1, 0.0, 0.0)  # (m, m, rad, m/s, m/s, m/s^2, ...)
    noise: NoiseMode = "uniform"  # truncated_gaussian: mean (low + high) / 2, std half-range, clipped
    max_yaw_rate: float = 0.85  # [rad/s]
    max_steering: float = 2.0 * math.pi / 3.0  # [rad]
    min_steering_speed_mps: float = 0.2  # [m/s] slower: steering angle 0
    wheel_base_m: float = VehicleParameters().wheel_base  # [m] (Pacifica)
    refit_steps: int = 20  # future poses replaced by the quintic (t = 0.1 ... 2.0 s)
    heading_target_step: int = 10  # future index whose direction from the perturbed position is the start heading
    dt_s: float = 0.1  # [s] between future poses
    signed_acceleration: bool = True  # False: official |(ax, ay)| as the start acceleration

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_numbers, ("low", "high"), labels=STATE_NAMES)
        bad = [n for n, lo, hi in zip(STATE_NAMES, self.low, self.high) if lo > hi]
        if bad:
            raise ValueError(f"AugmentationConfig: expected low <= high, violated for {bad}")
        check_probability("AugmentationConfig.probability", self.probability)
        check_int("AugmentationConfig.refit_steps", self.refit_steps, minimum=2)
        check_int("AugmentationConfig.heading_target_step", self.heading_target_step, minimum=0)
        check_fields(self, check_positive, ("dt_s", "wheel_base_m"))


@dataclass(frozen=True, eq=False)
class AugmentedBatch:
    """Output of :func:`augment`.

    Attributes:
        features: batched raw features in the new (perturbed) ego frames.
        future: ``[B, T, 3]`` ego futures (x [m], y [m], heading [rad]) in the new frames.
        perturbed: ``[B]`` bool, True where the sample was perturbed (and its future refit).
        pose: ``[B, 3]`` the new frames in the original ego frames (0 where not perturbed).
    """

    features: FlowDriveFeatures
    future: torch.Tensor
    perturbed: torch.Tensor
    pose: torch.Tensor


def _ego_state_vector(ego: torch.Tensor) -> torch.Tensor:
    """``ego_current_state [B, 10]`` -> ``[B, 9]`` in :data:`STATE_NAMES` order (yaw from cos/sin)."""
    yaw = torch.atan2(ego[:, EgoChannel.SIN], ego[:, EgoChannel.COS])
    rest = [EgoChannel.VX, EgoChannel.VY, EgoChannel.AX, EgoChannel.AY, EgoChannel.STEERING, EgoChannel.YAW_RATE]
    return torch.cat([ego[:, :2], yaw.unsqueeze(1), ego[:, rest]], dim=1)


def _draw(
    batch: int, config: AugmentationConfig, generator: Optional[torch.Generator], device: torch.device
) -> Tuple[torch.Tensor, torch.Tensor]:
    source = generator.device if generator is not None else torch.device("cpu")
    u = torch.rand(batch, generator=generator, device=source)
    low = torch.tensor(config.low, dtype=torch.float32, device=source)
    high = torch.tensor(config.high, dtype=torch.float32, device=source)
    if config.noise == "uniform":
        noise = low + (high - low) * torch.rand(batch, len(STATE_NAMES), generator=generator, device=source)
    else:
        normal = torch.randn(batch, len(STATE_NAMES), generator=generator, device=source)
        noise = torch.maximum(torch.minimum(0.5 * (low + high) + 0.5 * (high - low) * normal, high), low)
    return u.to(device), noise.to(device)


def perturb_ego_state(
    ego: torch.Tensor, config: AugmentationConfig, generator: Optional[torch.Generator] = None
) -> Tuple[torch.Tensor, torch.Tensor]:
    """Steps 1-2 of the module docstring.

    Args:
        ego: ``ego_current_state [B, 10]`` (raw, ego frame).
        config: bounds and clamps.
        generator: per-call generator.

    Returns:
        ``state [B, 9]`` (:data:`STATE_NAMES`, in the original ego frame; unperturbed rows unchanged) and
        ``perturbed [B]`` bool.
    """
    if not isinstance(ego, torch.Tensor) or ego.dim() != 2 or ego.shape[1] != len(EgoChannel):
        shape = list(ego.shape) if isinstance(ego, torch.Tensor) else type(ego).__name__
        raise ValueError(f"ego_current_state: expected shape [B, {len(EgoChannel)}], got {shape}")
    state = _ego_state_vector(ego)
    u, noise = _draw(ego.shape[0], config, generator, ego.device)
    noise = noise.to(state.dtype)
    selected = (u < config.probability) & (state[:, _VX].abs() >= config.min_speed_mps) & (noise != 0).any(dim=1)
    moved = state + noise
    vx = moved[:, _VX].clamp(min=0.0)
    yaw_rate = moved[:, _YAW_RATE].clamp(-config.max_yaw_rate, config.max_yaw_rate)
    slow = vx.abs() < config.min_steering_speed_mps
    steering = torch.atan(yaw_rate * config.wheel_base_m / torch.where(slow, torch.ones_like(vx), vx.abs()))
    steering = torch.where(slow, torch.zeros_like(steering), steering.clamp(-config.max_steering, config.max_steering))
    moved = torch.cat([moved[:, :_VX], vx[:, None], moved[:, _VY:_STEER], steering[:, None], yaw_rate[:, None]], 1)
    moved[:, _YAW] = wrap_angle_tensor(moved[:, _YAW])
    return torch.where(selected[:, None], moved, state), selected


def _cos_sin(heading: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    return torch.cos(heading), torch.sin(heading)


def refit_future(future: torch.Tensor, state: torch.Tensor, config: AugmentationConfig) -> torch.Tensor:
    """Step 3: the future ``[B, T, 3]`` (original ego frame) with poses ``0 .. refit_steps - 1`` replaced by the
    quintic from ``state [B, 9]`` (:data:`STATE_NAMES`, same frame) to pose ``refit_steps``."""
    n, dt = config.refit_steps, config.dt_s
    if future.dim() != 3 or future.shape[-1] != 3 or future.shape[1] <= max(n, config.heading_target_step):
        raise ValueError(
            f"future: expected shape [B, T > {max(n, config.heading_target_step)}, 3] for "
            f"refit_steps={n}, got {list(future.shape)}"
        )
    if state.shape != (future.shape[0], len(STATE_NAMES)):
        raise ValueError(f"state: expected shape [{future.shape[0]}, {len(STATE_NAMES)}], got {list(state.shape)}")
    target = future[:, config.heading_target_step, :2]
    start_heading = torch.atan2(target[:, 1] - state[:, _Y], target[:, 0] - state[:, _X])
    speed0 = torch.hypot(state[:, _VX], state[:, _VY])
    accel0 = state[:, _AX] if config.signed_acceleration else torch.hypot(state[:, _AX], state[:, _AY])
    cos0, sin0 = _cos_sin(start_heading)
    normal0 = speed0 * state[:, _YAW_RATE]

    # end state at pose n: second-order backward differences of poses n-2, n-1, n (exact for quadratic motion)
    p2, p1, p0 = future[:, n, :2], future[:, n - 1, :2], future[:, n - 2, :2]
    end_velocity = (3.0 * p2 - 4.0 * p1 + p0) / (2.0 * dt)
    end_acceleration = (p2 - 2.0 * p1 + p0) / dt**2

    duration = (n + 1) * dt
    times = torch.arange(1, n + 1, dtype=future.dtype, device=future.device) * dt
    coefficients = quintic_coefficients(
        torch.stack([state[:, _X], state[:, _Y]], -1),
        torch.stack([speed0 * cos0, speed0 * sin0], -1),
        torch.stack([accel0 * cos0 - normal0 * sin0, accel0 * sin0 + normal0 * cos0], -1),
        p2,
        end_velocity,
        end_acceleration,
        duration,
    )  # [B, 2, 6]
    position, velocity, _ = evaluate_quintic(coefficients, times)  # [B, 2, n]
    heading = torch.atan2(velocity[:, 1], velocity[:, 0])
    standing = torch.hypot(velocity[:, 0], velocity[:, 1]) < 1e-3  # no direction: keep the logged heading
    heading = torch.where(standing, future[:, :n, 2], heading)
    refit = torch.cat([position.transpose(1, 2), heading.unsqueeze(-1)], dim=-1)
    return torch.cat([refit, future[:, n:]], dim=1)


def augment(
    features: FlowDriveFeatures,
    future: torch.Tensor,
    config: AugmentationConfig,
    generator: Optional[torch.Generator] = None,
) -> AugmentedBatch:
    """Augment a raw batch (module docstring): perturb, refit the first 2 s of the future, re-centre everything.

    Args:
        features: batched raw features ``[B, ...]`` (ego frame, SI units).
        future: ``[B, T, 3]`` logged ego futures (x [m], y [m], heading [rad]) in the same frame.
        config: the settings; ``enabled=False`` returns the inputs unchanged without drawing.
        generator: per-call generator.
    """
    if not isinstance(features, FlowDriveFeatures) or not features.is_batched:
        raise ValueError("features: expected batched FlowDriveFeatures ([B, ...] on every field)")
    if not isinstance(future, torch.Tensor) or future.dim() != 3 or future.shape[0] != features.batch_size:
        shape = list(future.shape) if isinstance(future, torch.Tensor) else type(future).__name__
        raise ValueError(f"future: expected shape [{features.batch_size}, T, 3], got {shape}")
    if future.device != features.device:
        raise ValueError(f"future: expected device {features.device}, got {future.device}")
    batch = features.batch_size
    if not config.enabled:
        none = torch.zeros(batch, dtype=torch.bool, device=future.device)
        return AugmentedBatch(features, future, none, torch.zeros(batch, 3, dtype=future.dtype, device=future.device))
    ego = features.ego_current_state
    state, perturbed = perturb_ego_state(ego, config, generator)
    refit = refit_future(future, state.to(future.dtype), config)
    future = torch.where(perturbed[:, None, None], refit, future)
    pose = torch.where(perturbed[:, None], state[:, :3], torch.zeros_like(state[:, :3]))
    yaw = state[:, _YAW]
    updated = torch.stack(
        [
            state[:, _X],
            state[:, _Y],
            torch.cos(yaw),
            torch.sin(yaw),
            state[:, _VX],
            state[:, _VY],
            state[:, _AX],
            state[:, _AY],
            state[:, _STEER],
            state[:, _YAW_RATE],
        ],
        dim=1,
    )
    values = features.as_dict()
    values["ego_current_state"] = torch.where(perturbed[:, None], updated.to(ego.dtype), ego)
    moved = recenter(FlowDriveFeatures(**values), pose)
    return AugmentedBatch(moved, recenter_future(future, pose), perturbed, pose)
