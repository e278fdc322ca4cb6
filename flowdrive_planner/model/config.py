"""Hyper-parameters of :class:`~flowdrive_planner.model.net.FlowDriveNet`.

The defaults reproduce the official FlowDrive network (5,533,316 parameters). Deviation flags are ``False`` by
default; with every flag ``False`` the network computes the official function, except for the defect fix described
at ``first_token_always_valid`` (which only matters for scenes without a first neighbour). See ``docs/model.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Mapping

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.validation import check_fields, check_int, check_positive, check_probability

__all__ = ["ModelConfig"]

_SIZES = (  # the integer fields: every one a size >= 1
    "hidden_dim",
    "num_heads",
    "encoder_depth",
    "decoder_depth",
    "mixer_token_dim",
    "mixer_channel_dim",
    "time_frequency_dim",
    "horizon",
    "action_dim",
    "num_agents",
    "history",
    "num_static",
    "num_lanes",
    "lane_points",
)


@dataclass(frozen=True)
class ModelConfig:
    """Network sizes and behaviour flags (see ``docs/model.md`` for the architecture table)."""

    # --- widths and depths -----------------------------------------------------------------------------------------
    hidden_dim: int = 192  # D, token width of the encoder output and of the decoder
    num_heads: int = 6  # attention heads (encoder fusion, decoder self- and cross-attention)
    encoder_depth: int = 3  # Mixer blocks per branch and self-attention fusion blocks
    decoder_depth: int = 3  # DiT blocks
    mixer_token_dim: int = 64  # Mixer token axis after projecting the H history frames / P lane points
    mixer_channel_dim: int = 128  # Mixer channel width
    mlp_ratio: float = 4.0  # hidden width of the fusion and DiT MLPs = mlp_ratio * D
    dropout: float = 0.1  # every dropout (encoder MLPs, attention weights in encoder and decoder)
    drop_path: float = 0.1  # stochastic depth on both residual branches of the fusion blocks
    time_frequency_dim: int = 256  # sinusoidal time-embedding width before the time MLP
    # --- trajectory ------------------------------------------------------------------------------------------------
    horizon: int = 40  # T future poses (0.1 s apart); the decoder sees T + 1 tokens (current pose first)
    action_dim: int = 4  # (x, y, cos, sin) per pose, normalized
    time_scale: float = 2000.0  # the time embedding receives t * time_scale (t in [0, 1]; official: step index)
    # --- scene layout ----------------------------------------------------------------------------------------------
    num_agents: int = 32  # Na neighbour slots
    history: int = 21  # H neighbour frames (2 s at 10 Hz + current)
    num_static: int = 5  # Ns static-object slots
    num_lanes: int = 70  # Nl lane slots
    lane_points: int = 20  # P points per lane polyline
    # --- deviations from the official network (opt-in; they change the learned function) -------------------------
    decoder_sees_ego_kinematics: bool = False  # add an embedding of ego (vx, vy, ax, ay) to the adaLN condition
    adaln_zero_init: bool = False  # zero-initialise block/final adaLN and the final projection (DiT paper)
    cross_attention_residual: bool = False  # x <- x + CrossAttn(...) instead of x <- CrossAttn(...)
    # --- official quirk (reproduce it only on request) -------------------------------------------------------------
    # True: token 0 (first neighbour slot) counts as valid even when empty, as in the official encoder, which
    # clears mask[:, 0] through a view (attention, returned mask, decoder cross-attention and mean pooling).
    # False (default, the defect fix): token 0 is valid only if the first neighbour exists.
    first_token_always_valid: bool = False

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_int, _SIZES, minimum=1)
        check_fields(self, check_positive, ("mlp_ratio", "time_scale"))
        check_fields(self, check_probability, ("dropout", "drop_path"), include_one=False)
        if self.hidden_dim % self.num_heads:
            raise ValueError(
                f"ModelConfig.hidden_dim: expected a multiple of num_heads={self.num_heads}, got {self.hidden_dim}"
            )
        if self.time_frequency_dim % 2:
            raise ValueError(f"ModelConfig.time_frequency_dim: expected an even number, got {self.time_frequency_dim}")
        if self.action_dim != 4:
            raise ValueError(f"ModelConfig.action_dim: expected 4 (x, y, cos, sin), got {self.action_dim}")

    # ----------------------------------------------------------------------------------------------------------------
    @property
    def num_tokens(self) -> int:
        """N = Na + Ns + Nl scene tokens (107 by default)."""
        return self.num_agents + self.num_static + self.num_lanes

    @property
    def head_dim(self) -> int:
        """Width of one attention head, D / heads."""
        return self.hidden_dim // self.num_heads

    @property
    def mlp_hidden_dim(self) -> int:
        """Hidden width of the fusion and DiT MLPs."""
        return int(self.hidden_dim * self.mlp_ratio)

    def to_dict(self) -> Dict[str, Any]:
        """Plain ``{field: value}`` mapping (for checkpoints and YAML)."""
        return to_mapping(self)

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`; absent fields take their defaults, unknown fields are an error."""
        return from_mapping(cls, mapping)
