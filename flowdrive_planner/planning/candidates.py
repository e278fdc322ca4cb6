"""Recipe step 3: candidate trajectories from one encoded scene, and their conversion to ego-frame poses.

``FlowDrive`` draws one sample without guidance; ``FlowDrive*`` draws ``K`` moderated-guidance candidates (default
30 = 5 lateral offsets x 6 noises) in one batch of ``K`` rows from the same :class:`SceneContext`.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from typing import Any, Dict, Literal, Optional, Tuple

import torch

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.features.normalize import StateNormalizer
from flowdrive_planner.flow import CandidateMode, GuidanceConfig, ScheduleName, sample_candidates
from flowdrive_planner.validation import check_int

__all__ = ["PLANNER_MODES", "FlowSampler", "PlannerMode", "SamplingConfig", "decode_candidates"]

PlannerMode = Literal["flowdrive", "flowdrive_star"]
PLANNER_MODES: Tuple[str, ...] = typing.get_args(PlannerMode)


@dataclass(frozen=True)
class SamplingConfig:
    """Euler sampling settings (one YAML node)."""

    num_steps: int = 8  # Euler steps (velocity calls)
    schedule: ScheduleName = "uniform"  # "uniform" | "official" (the schedule the released weights were sampled with)
    candidate_mode: CandidateMode = "independent"  # "independent" | "branching" (FlowDrive* only; one noise per group)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)  # FlowDrive* candidate set (ego-heading guidance)

    def __post_init__(self) -> None:
        check_types(self)
        check_int("SamplingConfig.num_steps", self.num_steps, minimum=1)


class FlowSampler:
    """Draws the candidates of one planning step: ``sampler(net, context, generator) -> [B, K, T, 4]`` normalized.

    Args:
        mode: ``"flowdrive"`` (K = 1, no guidance) or ``"flowdrive_star"`` (``config.guidance``).
        config: sampling settings.
    """

    def __init__(self, mode: PlannerMode = "flowdrive_star", config: Optional[SamplingConfig] = None) -> None:
        if mode not in PLANNER_MODES:
            raise ValueError(f"FlowSampler.mode: expected one of {PLANNER_MODES}, got {mode!r}")
        self.mode = mode
        self.config = config if config is not None else SamplingConfig()

    @property
    def num_candidates(self) -> int:
        """``K``."""
        return 1 if self.mode == "flowdrive" else self.config.guidance.num_candidates

    def __call__(self, net: Any, context: Any, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """``[B, K, T, 4]`` normalized candidates (x, y, cos, sin) for the ``B`` scenes of ``context``."""
        config = self.config
        shape = _trajectory_shape(net)
        if self.mode == "flowdrive":
            return sample_candidates(
                net, context, 1, generator, "independent", config.num_steps, config.schedule, **shape
            )
        return sample_candidates(
            net, context, config.guidance, generator, config.candidate_mode, config.num_steps, config.schedule, **shape
        )


def _trajectory_shape(net: Any) -> Dict[str, Any]:
    """``horizon``, ``action_dim`` and ``time_scale`` of a network with a ``ModelConfig`` (a stub without one gets
    the sampler's defaults, the released layout)."""
    config = getattr(net, "config", None)
    names = ("horizon", "action_dim", "time_scale")
    if config is None or not all(hasattr(config, name) for name in names):
        return {}
    return {name: getattr(config, name) for name in names}


def decode_candidates(normalized: torch.Tensor, normalizer: StateNormalizer) -> torch.Tensor:
    """Ego-frame poses ``[..., T, 3]`` (x [m], y [m], heading = atan2(sin, cos) [rad]) from normalized samples
    ``[..., T, 4]``."""
    if not isinstance(normalized, torch.Tensor) or normalized.dim() < 2 or normalized.shape[-1] != 4:
        shape = list(normalized.shape) if isinstance(normalized, torch.Tensor) else type(normalized).__name__
        raise ValueError(f"normalized: expected a tensor of shape [..., T, 4] (x, y, cos, sin), got {shape}")
    raw = normalizer.denormalize(normalized)
    heading = torch.atan2(raw[..., 3], raw[..., 2])
    return torch.cat([raw[..., :2], heading[..., None]], dim=-1)
