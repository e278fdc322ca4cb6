""":class:`FlowDriveNet`: scene encoder + ego-trajectory DiT, with the flow-velocity interface.

1. :meth:`FlowDriveNet.encode` normalizes raw features, runs the encoder once and returns a :class:`SceneContext`
   holding everything the decoder reuses across Euler steps.
2. :meth:`FlowDriveNet.velocity` evaluates the DiT at ``(x_t, t)`` against that context, as often as the sampler
   needs; ``context.repeat_interleave(K)`` gives K candidates per scene without recomputing or copying anything.

Conventions: flow time ``t`` in [0, 1] with t = 0 noise and t = 1 data; the velocity is ``data - noise`` in
normalized state units (x, y, cos, sin). The time embedding receives ``t * config.time_scale``, so
``t = k / 2000`` gives the official integer step ``k`` exactly (float32 ``k / 2000 * 2000`` rounds back to ``k``
for all but 21 of the 2000 steps; those differ by one float32 ulp of ``k``).

Shapes: S scenes, K candidates per scene, B = S * K rows, T future steps, N scene tokens, D = hidden_dim.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Union, cast

import torch
from torch import nn

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.features.normalize import FeatureNormalizer, NormalizationStats, StateNormalizer
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.decoder import DecoderCache, TrajectoryDecoder
from flowdrive_planner.model.encoder import SceneEncoder
from flowdrive_planner.model.layers import MultiheadAttention

__all__ = ["FlowDriveNet", "SceneContext"]

_KINEMATICS = slice(4, 8)  # vx, vy, ax, ay in ego_current_state


@dataclass(frozen=True, eq=False)
class SceneContext:
    """The encoder's output for ``S`` scenes, with the decoder's per-scene cache.

    Each scene stands for ``repeats`` consecutive rows (``B = S * repeats``, sample-major: row ``s * repeats + k`` is
    candidate k of scene s). Everything is stored once per scene; the per-row views (:attr:`tokens`, :attr:`mask`,
    ...) are expanded on access, and the decoder uses the per-scene tensors directly, so repeating a context costs
    nothing. All tensors keep their autograd history (training encodes, then calls the velocity with gradients).

    Attributes:
        scene_tokens: ``[S, N, D]`` encoder tokens, zero where padded.
        scene_mask: ``[S, N]`` bool, True = padded token.
        scene_ego_pose: ``[S, 4]`` normalized current ego pose (x, y, cos, sin) = decoder token 0.
        scene_ego_state: ``[S, 10]`` raw ``ego_current_state`` (ego frame, SI units; e.g. speed for guidance).
        cache: cross-attention keys/values of every decoder block and the pooled context, at batch ``S``.
        repeats: rows per scene (``>= 1``).
    """

    scene_tokens: torch.Tensor
    scene_mask: torch.Tensor
    scene_ego_pose: torch.Tensor
    scene_ego_state: torch.Tensor
    cache: DecoderCache
    repeats: int = 1

    def __post_init__(self) -> None:
        if self.scene_tokens.dim() != 3:
            raise ValueError(
                f"SceneContext.scene_tokens: expected shape [S, N, D], got {list(self.scene_tokens.shape)}"
            )
        s, n, _ = self.scene_tokens.shape
        expected = {"scene_mask": [s, n], "scene_ego_pose": [s, 4], "scene_ego_state": [s, 10]}
        for name, shape in expected.items():
            if list(getattr(self, name).shape) != shape:
                raise ValueError(f"SceneContext.{name}: expected shape {shape}, got {list(getattr(self, name).shape)}")
        if self.scene_mask.dtype != torch.bool:
            raise ValueError(f"SceneContext.scene_mask: expected dtype torch.bool, got {self.scene_mask.dtype}")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ValueError(f"SceneContext.repeats: expected an int >= 1, got {self.repeats!r}")

    @property
    def num_scenes(self) -> int:
        """``S``."""
        return int(self.scene_tokens.shape[0])

    @property
    def batch_size(self) -> int:
        """``B = S * repeats``, the batch that :meth:`FlowDriveNet.velocity` expects."""
        return self.num_scenes * self.repeats

    def _rows(self, tensor: torch.Tensor) -> torch.Tensor:
        """``[S, ...] -> [S * repeats, ...]`` (a view when ``S == 1`` or ``repeats == 1``)."""
        if self.repeats == 1:
            return tensor
        s, rest = tensor.shape[0], tensor.shape[1:]
        return tensor.unsqueeze(1).expand(s, self.repeats, *rest).reshape(s * self.repeats, *rest)  # [B, ...]

    @property
    def tokens(self) -> torch.Tensor:
        """``[B, N, D]`` encoder tokens per row (padded tokens zero)."""
        return self._rows(self.scene_tokens)

    @property
    def mask(self) -> torch.Tensor:
        """``[B, N]`` bool, True = padded."""
        return self._rows(self.scene_mask)

    @property
    def ego_pose(self) -> torch.Tensor:
        """``[B, 4]`` normalized current ego pose (x, y, cos, sin)."""
        return self._rows(self.scene_ego_pose)

    @property
    def ego_state(self) -> torch.Tensor:
        """``[B, 10]`` raw ``ego_current_state`` (:class:`~flowdrive_planner.features.layout.EgoChannel`)."""
        return self._rows(self.scene_ego_state)

    @property
    def pooled(self) -> torch.Tensor:
        """``[B, D]`` masked-mean pooled context (the scene part of the adaLN condition)."""
        return self._rows(self.cache.pooled)

    def repeat_interleave(self, repeats: int) -> SceneContext:
        """Each row repeated ``repeats`` times consecutively: ``[B] -> [B * repeats]`` (no copy, no recomputation)."""
        if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
            raise ValueError(f"SceneContext.repeat_interleave: expected repeats >= 1, got {repeats!r}")
        return replace(self, repeats=self.repeats * repeats)


class FlowDriveNet(nn.Module):
    """The FlowDrive network. ``encoder`` and ``decoder`` register their parameters in the official order.

    Args:
        config: sizes and flags (default: the official network).
        stats: normalization statistics applied inside :meth:`encode` (default: the official ones).
    """

    def __init__(self, config: Optional[ModelConfig] = None, stats: Optional[NormalizationStats] = None) -> None:
        super().__init__()
        self.config = config if config is not None else ModelConfig()
        self.stats = stats if stats is not None else NormalizationStats()
        self.normalizer = FeatureNormalizer(self.stats)
        self.state_normalizer = StateNormalizer(self.stats)
        self.encoder = SceneEncoder(self.config)
        self.decoder = TrajectoryDecoder(self.config)
        _init_encoder(self.encoder)
        _init_decoder(self.decoder, self.config)

    def num_parameters(self) -> int:
        """Total number of parameters (5,533,316 for the default config)."""
        return sum(p.numel() for p in self.parameters())

    def encode(self, features: FlowDriveFeatures) -> SceneContext:
        """Raw features (batched ``[S, ...]`` or one unbatched sample -> ``S = 1``) -> :class:`SceneContext`.

        Normalizes with ``self.stats``, runs the encoder once and precomputes everything the decoder reuses across
        Euler steps (cross-attention keys/values of every block, pooled context).
        """
        if not isinstance(features, FlowDriveFeatures):
            raise ValueError(f"FlowDriveNet.encode: expected FlowDriveFeatures, got {type(features).__name__}")
        features = features.batched()
        self._check_features(features)
        normalized = self.normalizer.normalize(features)
        tokens, padding = self.encoder(normalized)  # [S, N, D], [S, N]
        ego = normalized.ego_current_state  # [S, 10]
        cache = self.decoder.prepare(tokens, padding, ego[:, _KINEMATICS])  # keys/values, pooled [S, D]
        return SceneContext(tokens, padding, ego[:, :4], features.ego_current_state, cache)

    def velocity(self, x_t: torch.Tensor, t: Union[torch.Tensor, float], context: SceneContext) -> torch.Tensor:
        """Flow velocity (data - noise) at ``x_t [B, T, 4]`` (normalized future), flow time ``t [B]`` in [0, 1].

        ``B`` must equal ``context.batch_size``; token 0 (the current pose) is prepended here and its output
        dropped. Returns ``[B, T, 4]`` in normalized units per unit flow time.
        """
        self._check_sample(x_t, context)
        sample = torch.cat([context.ego_pose.unsqueeze(1).to(x_t.dtype), x_t], dim=1)  # [B, T + 1, 4]
        time = self._scaled_time(t, x_t.shape[0], x_t)  # [B]
        return self.decoder(sample, time, context.cache, context.repeats)[:, 1:]  # [B, T, 4]

    def forward(self, features: FlowDriveFeatures, x_t: torch.Tensor, t: Union[torch.Tensor, float]) -> torch.Tensor:
        """``velocity(x_t, t, encode(features))`` (one noisy sample per scene, e.g. for training): ``[S, T, 4]``."""
        return self.velocity(x_t, t, self.encode(features))

    # --- argument checks -----------------------------------------------------------------------------------------
    def _check_features(self, features: FlowDriveFeatures) -> None:
        c = self.config
        expected = {
            "neighbor_agents_past": (c.num_agents, c.history),
            "static_objects": (c.num_static,),
            "lanes": (c.num_lanes, c.lane_points),
        }
        for name, sizes in expected.items():
            got = tuple(getattr(features, name).shape[1 : 1 + len(sizes)])
            if got != sizes:
                raise ValueError(
                    f"FlowDriveNet.encode: features.{name} expected leading sizes {list(sizes)} after "
                    f"the batch (from ModelConfig), got {list(got)}"
                )
        route = features.lanes_is_route
        if route.numel() and bool(((route != 0) & (route != 1)).any()):
            raise ValueError(
                f"FlowDriveNet.encode: features.lanes_is_route expected values in {{0, 1}}, got "
                f"{sorted(set(route.unique().tolist()))}"
            )

    def _check_sample(self, x_t: torch.Tensor, context: SceneContext) -> None:
        expected = [context.batch_size, self.config.horizon, self.config.action_dim]
        if not isinstance(x_t, torch.Tensor) or list(x_t.shape) != expected:
            shape = list(x_t.shape) if isinstance(x_t, torch.Tensor) else type(x_t).__name__
            raise ValueError(
                f"FlowDriveNet.velocity: x_t expected shape {expected} (context batch "
                f"{context.batch_size}), got {shape}"
            )

    def _scaled_time(self, t: Union[torch.Tensor, float], batch: int, like: torch.Tensor) -> torch.Tensor:
        """Flow time (scalar or ``[B]``, float) -> ``[B]`` float32 ``t * time_scale``."""
        t = torch.as_tensor(t, device=like.device)
        if t.dim() == 0:
            t = t.expand(batch)  # [B]
        if t.shape != (batch,) or not t.dtype.is_floating_point:
            raise ValueError(
                f"FlowDriveNet.velocity: t expected a float tensor of shape [{batch}] (or a scalar), "
                f"got {t.dtype} {list(t.shape)}"
            )
        # multiply in t's own precision (float32 t = k / 2000 then rounds back to the integer k), then float32
        return (t * self.config.time_scale).to(torch.float32)  # [B]


# --- initialisation (the official scheme, plus the opt-in adaLN-Zero) ----------------------------------------------
# Applied once at construction. Draws use torch's global generator, like any ``nn.Module`` constructor; seed it (or
# load weights) for reproducible networks.
EMBEDDING_STD = 0.02  # N(0, 0.02) for embeddings and the listed small projections


def _basic_init(module: nn.Module) -> None:
    """Xavier-uniform Linear weights (attention input projections included) with zero biases; LayerNorm 1 / 0;
    Embedding N(0, 0.02)."""
    if isinstance(module, nn.Linear):
        nn.init.xavier_uniform_(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, MultiheadAttention):
        # like nn.MultiheadAttention: one xavier draw over the stacked [3D, D] query/key/value matrix
        nn.init.xavier_uniform_(module.in_proj_weight)
        nn.init.zeros_(module.in_proj_bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Embedding):
        nn.init.normal_(module.weight, mean=0.0, std=EMBEDDING_STD)


def _init_encoder(encoder: SceneEncoder) -> None:
    """Official encoder scheme: the basic rule everywhere (the positional Linear stays xavier), then
    N(0, 0.02) weights for the neighbour type, lane speed-limit and lane traffic-light projections."""
    encoder.apply(_basic_init)
    nn.init.normal_(encoder.neighbor_encoder.type_emb.weight, std=EMBEDDING_STD)
    nn.init.normal_(encoder.lane_encoder.speed_limit_emb.weight, std=EMBEDDING_STD)
    nn.init.normal_(encoder.lane_encoder.traffic_emb.weight, std=EMBEDDING_STD)


def _init_decoder(decoder: TrajectoryDecoder, config: ModelConfig) -> None:
    """Official DiT scheme: the basic rule everywhere, including the adaLN projections and the output layer (so
    this is *not* adaLN-Zero unless ``config.adaln_zero_init``); time-MLP weights and the token positional
    embedding N(0, 0.02). The optional ego-kinematics embedding starts at zero, so enabling it leaves the initial
    (or imported) function unchanged."""
    decoder.apply(_basic_init)
    for index in (0, 2):  # the two Linear layers of the time MLP
        nn.init.normal_(cast(nn.Linear, decoder.t_embedder.mlp[index]).weight, std=EMBEDDING_STD)
    nn.init.normal_(decoder.pos_emb, mean=0.0, std=EMBEDDING_STD)
    if decoder.ego_kinematics_emb is not None:
        nn.init.zeros_(decoder.ego_kinematics_emb.weight)
        nn.init.zeros_(decoder.ego_kinematics_emb.bias)
    if config.adaln_zero_init:
        # adaLN-Zero (DiT): every block starts as the identity on its modulated branches, the output at zero
        final = decoder.final_layer
        linears = [cast(nn.Linear, block.adaLN_modulation[1]) for block in decoder.dit_blocks]
        linears += [cast(nn.Linear, final.adaLN_modulation[1]), final.output_linear]
        for linear in linears:
            nn.init.zeros_(linear.weight)
            nn.init.zeros_(linear.bias)
