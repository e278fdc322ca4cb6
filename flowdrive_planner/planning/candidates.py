"""Recipe step 3: candidate trajectories from one encoded scene, and their conversion to ego-frame poses.

``FlowDrive`` draws one sample without guidance; ``FlowDrive*`` draws ``K`` moderated-guidance candidates (default
30 = 5 lateral offsets x 6 noises) in one batch of ``K`` rows from the same :class:`SceneContext`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Dict, Literal, Mapping, Optional, Tuple, cast

import torch

from flowdrive_planner.features.normalize import StateNormalizer
from flowdrive_planner.flow import CandidateMode, GuidanceConfig, ScheduleName, sample_candidates
from flowdrive_planner.validation import known_fields

__all__ = ["PLANNER_MODES", "FlowSampler", "PlannerMode", "SamplingConfig", "decode_candidates"]

PlannerMode = Literal["flowdrive", "flowdrive_star"]
PLANNER_MODES: Tuple[str, ...] = ("flowdrive", "flowdrive_star")


@dataclass(frozen=True)
class SamplingConfig:
    """Euler sampling settings (one YAML node)."""

    num_steps: int = 8  # Euler steps (velocity calls)
    schedule: str = "uniform"  # "uniform" | "official" (the schedule the released weights were sampled with)
    candidate_mode: str = "independent"  # "independent" | "branching" (FlowDrive* only; one noise per group)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)  # FlowDrive* candidate set

    def __post_init__(self) -> None:
        if isinstance(self.num_steps, bool) or not isinstance(self.num_steps, int) or self.num_steps < 1:
            raise ValueError(f"SamplingConfig.num_steps: expected an int >= 1, got {self.num_steps!r}")
        if self.schedule not in ("uniform", "official"):
            raise ValueError(f"SamplingConfig.schedule: expected 'uniform' or 'official', got {self.schedule!r}")
        if self.candidate_mode not in ("independent", "branching"):
            raise ValueError(
                f"SamplingConfig.candidate_mode: expected 'independent' or 'branching', got {self.candidate_mode!r}"
            )
        if isinstance(self.guidance, Mapping):
            object.__setattr__(self, "guidance", GuidanceConfig(**dict(self.guidance)))
        if not isinstance(self.guidance, GuidanceConfig):
            raise ValueError(f"SamplingConfig.guidance: expected a GuidanceConfig, got {type(self.guidance).__name__}")
        if self.guidance.direction != "ego_heading":
            raise ValueError(
                "SamplingConfig.guidance.direction: the planning core supports 'ego_heading' only, "
                f"got {self.guidance.direction!r}"
            )

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SamplingConfig:
        """Build from a plain mapping (a YAML node, ``guidance`` as a nested mapping); unknown keys fail."""
        return cls(**known_fields(cls, values))

    def to_dict(self) -> Dict[str, Any]:
        """Plain mapping that :meth:`from_dict` turns back into this config."""
        values = dataclasses.asdict(self)
        values["guidance"] = {key: list(v) if isinstance(v, tuple) else v for key, v in values["guidance"].items()}
        return values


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
        schedule = cast(ScheduleName, config.schedule)
        shape = _trajectory_shape(net)
        if self.mode == "flowdrive":
            return sample_candidates(net, context, 1, generator, "independent", config.num_steps, schedule, **shape)
        mode = cast(CandidateMode, config.candidate_mode)
        return sample_candidates(net, context, config.guidance, generator, mode, config.num_steps, schedule, **shape)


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
