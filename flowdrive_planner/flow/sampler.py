"""Euler sampling of the learned flow, and K-candidate sampling from one encoder pass.

``euler_sample`` integrates ``dx/dt = v(x, t, context)`` from noise at ``t = 0`` to data at ``t = 1`` with the
steps of an :class:`~flowdrive_planner.flow.schedule.EulerSchedule` (default 8 uniform steps), applying an optional
injection (moderated guidance) after the update that reaches each injection time.

``sample_candidates`` draws ``K`` candidates per scene in ONE batch of ``B * K`` rows (sample-major: row
``b * K + s``), reusing one encoded :class:`SceneContext` through ``context.repeat_interleave``:

- ``"independent"``: every candidate has its own noise;
- ``"branching"``: one base noise per group (``GuidanceConfig.num_groups``, the longitudinal-factor index
  ``s // M``); the ``B * F`` base samples are integrated alone up to the first injection step, then each is copied
  to its ``M`` lateral offsets, guided, and integrated on. Before the first injection every offset of a group would
  follow the same trajectory anyway, so this equals independent sampling with the noise shared inside each group
  and saves ``(K - F) / K`` of the rows of the early steps.

Everything is functional (no in-place updates of inputs), so it runs under ``torch.inference_mode()``.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Literal, Optional, Protocol, Tuple, Union

import torch

from flowdrive_planner.flow.guidance import GuidanceConfig, LaneTangents, ModeratedGuidance
from flowdrive_planner.flow.path import draw_noise
from flowdrive_planner.flow.schedule import EulerSchedule, ScheduleName, injection_steps, make_schedule

__all__ = [
    "CandidateMode",
    "Injection",
    "VelocityFn",
    "as_velocity_fn",
    "euler_sample",
    "sample_candidates",
]

VelocityFn = Callable[[torch.Tensor, torch.Tensor, Any], torch.Tensor]
"""``velocity(x_t [N, T, D], t [N] flow time, context) -> [N, T, D]`` (data minus noise), like
``FlowDriveNet.velocity``."""

CandidateMode = Literal["independent", "branching"]


class Injection(Protocol):
    """Something applied to the sample after selected Euler updates (e.g. :class:`ModeratedGuidance`)."""

    @property
    def injection_times(self) -> Tuple[float, ...]:
        """Flow times in (0, 1] after whose update :meth:`__call__` runs."""
        ...

    def __call__(self, x_t: torch.Tensor) -> torch.Tensor:
        """The modified sample ``[N, T, D]``."""
        ...


def as_velocity_fn(model: Any) -> VelocityFn:
    """``model.velocity`` if the model has one (a ``FlowDriveNet``), else the callable itself."""
    velocity = getattr(model, "velocity", None)
    if callable(velocity):
        return velocity
    if callable(model):
        return model
    raise ValueError(f"model: expected a FlowDriveNet or a velocity function, got {type(model).__name__}")


def _check_state(name: str, x: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor) or x.dim() != 3:
        shape = list(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise ValueError(f"{name}: expected a tensor of shape [N, T, D], got {shape}")
    if not x.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor, got {x.dtype}")


def _euler_steps(
    velocity_fn: VelocityFn,
    x: torch.Tensor,
    context: Any,
    schedule: EulerSchedule,
    steps: range,
    injections: Dict[int, Callable[[torch.Tensor], torch.Tensor]],
) -> torch.Tensor:
    """Euler steps ``steps`` of ``schedule`` from ``x``; ``injections[i]`` runs after the update of step ``i``."""
    sizes = schedule.step_sizes
    for i in steps:
        t = torch.full((x.shape[0],), schedule.network_times[i], dtype=x.dtype, device=x.device)
        v = velocity_fn(x, t, context)
        if v.shape != x.shape:
            raise ValueError(f"velocity_fn: expected an output of shape {list(x.shape)}, got {list(v.shape)}")
        x = x + sizes[i] * v
        inject = injections.get(i)
        if inject is not None:
            x = inject(x)
    return x


def euler_sample(
    velocity_fn: VelocityFn,
    x0: torch.Tensor,
    context: Any,
    num_steps: int = 8,
    schedule: Union[ScheduleName, EulerSchedule] = "uniform",
    guidance: Optional[Injection] = None,
    time_scale: float = 2000,
) -> torch.Tensor:
    """Integrate the flow from noise ``x0`` at ``t = 0`` to a sample at ``t = 1``.

    Args:
        velocity_fn: ``(x_t [N, T, D], t [N], context) -> [N, T, D]``, e.g. ``FlowDriveNet.velocity``.
        x0: noise ``[N, T, D]`` (normalized units; rows must match ``context``'s batch).
        context: passed through to ``velocity_fn`` unchanged (a ``SceneContext`` of batch ``N``).
        num_steps: number of Euler steps / velocity calls.
        schedule: ``"uniform"`` (``t_i = i / n``), ``"official"`` or an explicit :class:`EulerSchedule`.
        guidance: optional injection applied after the update reaching each of its ``injection_times``.
        time_scale: training grid size, only used by the ``"official"`` schedule.

    Returns:
        The sample ``[N, T, D]`` at ``t = 1`` (normalized units).
    """
    _check_state("x0", x0)
    plan = make_schedule(schedule, num_steps, time_scale)
    injections: Dict[int, Callable[[torch.Tensor], torch.Tensor]] = {}
    if guidance is not None:
        injections = dict.fromkeys(injection_steps(plan, guidance.injection_times), guidance)
    return _euler_steps(velocity_fn, x0, context, plan, range(plan.num_steps), injections)


def _noise(
    noise: Optional[torch.Tensor],
    batch: int,
    rows: int,
    horizon: int,
    dim: int,
    generator: Optional[torch.Generator],
    like: Optional[torch.Tensor],
) -> torch.Tensor:
    """Noise ``[batch * rows, horizon, dim]``: the given ``[batch, rows, horizon, dim]`` flattened, or fresh."""
    if noise is None:
        device = like.device if like is not None else None
        return draw_noise(batch * rows, horizon, dim, generator, device=device)
    if noise.dim() != 4 or noise.shape[:2] != (batch, rows):
        raise ValueError(f"noise: expected shape [{batch}, {rows}, T, D], got {list(noise.shape)}")
    return noise.reshape(batch * rows, *noise.shape[2:])


def sample_candidates(
    model: Any,
    context: Any,
    candidates: Union[int, GuidanceConfig],
    generator: Optional[torch.Generator] = None,
    mode: CandidateMode = "independent",
    num_steps: int = 8,
    schedule: Union[ScheduleName, EulerSchedule] = "uniform",
    noise: Optional[torch.Tensor] = None,
    lane_tangents: Optional[LaneTangents] = None,
    horizon: int = 40,
    action_dim: int = 4,
    time_scale: float = 2000,
) -> torch.Tensor:
    """``K`` candidate trajectories per scene from one encoded context, in one batch.

    Args:
        model: a ``FlowDriveNet`` (its ``velocity`` is used) or a velocity function.
        context: the encoded scenes (batch ``B``): anything with ``batch_size``, ``repeat_interleave(K)`` and, with
            guidance, ``ego_state [B, 10]`` (raw) and ``ego_pose [B, 4]`` (normalized) -- a ``SceneContext``.
        candidates: ``K`` (no guidance) or a :class:`GuidanceConfig` (``K = config.num_candidates``).
        generator: per-call generator for the noise (ignored when ``noise`` is given).
        mode: ``"independent"`` or ``"branching"`` (needs a :class:`GuidanceConfig`; see the module docstring).
        num_steps: Euler steps.
        schedule: ``"uniform"``, ``"official"`` or an :class:`EulerSchedule`.
        noise: optional initial noise, ``[B, K, T, D]`` (independent) or ``[B, F, T, D]`` (branching, one per
            group).
        lane_tangents: per-point guidance directions (``"lane"``; default None: the ego heading), see
            :mod:`flowdrive_planner.flow.guidance`.
        horizon: ``T`` when noise is drawn here.
        action_dim: ``D`` when noise is drawn here.
        time_scale: training grid size, for the ``"official"`` schedule.

    Returns:
        ``[B, K, T, D]`` normalized candidates; candidate ``s`` uses factor ``s // M`` and lateral offset ``s % M``.
    """
    velocity_fn = as_velocity_fn(model)
    batch = int(context.batch_size)
    config = candidates if isinstance(candidates, GuidanceConfig) else None
    if config is None:
        if isinstance(candidates, bool) or not isinstance(candidates, int) or candidates < 1:
            raise ValueError(f"candidates: expected a positive integer or a GuidanceConfig, got {candidates!r}")
        k = candidates
    else:
        k = config.num_candidates
    if mode not in ("independent", "branching"):
        raise ValueError(f"mode: expected 'independent' or 'branching', got {mode!r}")
    plan = make_schedule(schedule, num_steps, time_scale)
    like = getattr(context, "ego_pose", None)
    guidance: Optional[ModeratedGuidance] = None
    steps: Tuple[int, ...] = ()
    if config is not None and config.injection_times:
        guidance = ModeratedGuidance.for_candidates(config, context.ego_state, context.ego_pose, lane_tangents)
        steps = injection_steps(plan, config.injection_times)
    injections: Dict[int, Callable[[torch.Tensor], torch.Tensor]] = {}
    if guidance is not None:
        injections = dict.fromkeys(steps, guidance)

    if mode == "independent":
        x = _noise(noise, batch, k, horizon, action_dim, generator, like)
        x = _euler_steps(velocity_fn, x, context.repeat_interleave(k), plan, range(plan.num_steps), injections)
        return x.reshape(batch, k, *x.shape[1:])

    if config is None or not steps:
        raise ValueError("mode: 'branching' needs a GuidanceConfig with at least one injection time")
    groups, per_group = config.num_groups, config.num_lateral
    first = min(steps)
    x = _noise(noise, batch, groups, horizon, action_dim, generator, like)
    # Up to and including the update of step `first`, all offsets of a group share one trajectory.
    x = _euler_steps(velocity_fn, x, context.repeat_interleave(groups), plan, range(first + 1), {})
    x = injections[first](x.repeat_interleave(per_group, dim=0))
    x = _euler_steps(velocity_fn, x, context.repeat_interleave(k), plan, range(first + 1, plan.num_steps), injections)
    return x.reshape(batch, k, *x.shape[1:])
