""":class:`FlowDriveNet`: scene encoder + ego-trajectory DiT, with the flow-velocity interface.

Conventions: flow time ``t`` in [0, 1] with t = 0 noise and t = 1 data; the velocity is ``data - noise`` in
normalized state units (x, y, cos, sin). The time embedding receives ``t * config.time_scale``, so
``t = k / 2000`` gives the official integer step ``k`` exactly (float32 ``k / 2000 * 2000`` rounds back to ``k``
for all but 21 of the 2000 steps; those differ by one float32 ulp of ``k``).
"""

from __future__ import annotations

from typing import Optional, Union

import torch
from torch import nn

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.features.normalize import FeatureNormalizer, NormalizationStats, StateNormalizer
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.context import SceneContext
from flowdrive_planner.model.decoder import TrajectoryDecoder
from flowdrive_planner.model.encoder import SceneEncoder
from flowdrive_planner.model.init import init_decoder, init_encoder

__all__ = ["FlowDriveNet"]

_KINEMATICS = slice(4, 8)  # vx, vy, ax, ay in ego_current_state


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
        init_encoder(self.encoder)
        init_decoder(self.decoder, self.config)

    def num_parameters(self) -> int:
        """Total number of parameters (5,533,316 for the default config)."""
        return sum(p.numel() for p in self.parameters())

    # ----------------------------------------------------------------------------------------------------------------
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

    def encode(self, features: FlowDriveFeatures) -> SceneContext:
        """Raw features (batched ``[B, ...]`` or one unbatched sample -> ``B = 1``) -> :class:`SceneContext`.

        Normalizes with ``self.stats``, runs the encoder once and precomputes everything the decoder reuses across
        Euler steps (cross-attention keys/values of every block, pooled context).
        """
        if not isinstance(features, FlowDriveFeatures):
            raise ValueError(f"FlowDriveNet.encode: expected FlowDriveFeatures, got {type(features).__name__}")
        features = features.batched()
        self._check_features(features)
        normalized = self.normalizer.normalize(features)
        tokens, padding = self.encoder(normalized)
        ego = normalized.ego_current_state
        cache = self.decoder.prepare(tokens, padding, ego[:, _KINEMATICS])
        return SceneContext(tokens, padding, ego[:, :4], features.ego_current_state, cache)

    def _scaled_time(self, t: Union[torch.Tensor, float], batch: int, like: torch.Tensor) -> torch.Tensor:
        t = torch.as_tensor(t, device=like.device)
        if t.dim() == 0:
            t = t.expand(batch)
        if t.shape != (batch,) or not t.dtype.is_floating_point:
            raise ValueError(
                f"FlowDriveNet.velocity: t expected a float tensor of shape [{batch}] (or a scalar), "
                f"got {t.dtype} {list(t.shape)}"
            )
        # multiply in t's own precision (float32 t = k / 2000 then rounds back to the integer k), then float32
        return (t * self.config.time_scale).to(torch.float32)

    def _check_sample(self, x_t: torch.Tensor, context: SceneContext) -> None:
        expected = [context.batch_size, self.config.horizon, self.config.action_dim]
        if not isinstance(x_t, torch.Tensor) or list(x_t.shape) != expected:
            shape = list(x_t.shape) if isinstance(x_t, torch.Tensor) else type(x_t).__name__
            raise ValueError(
                f"FlowDriveNet.velocity: x_t expected shape {expected} (context batch "
                f"{context.batch_size}), got {shape}"
            )

    def velocity(self, x_t: torch.Tensor, t: Union[torch.Tensor, float], context: SceneContext) -> torch.Tensor:
        """Flow velocity (data - noise) at ``x_t [B, T, 4]`` (normalized future), flow time ``t [B]`` in [0, 1].

        ``B`` must equal ``context.batch_size``; token 0 (the current pose) is prepended here and its output
        dropped. Returns ``[B, T, 4]`` in normalized units per unit flow time.
        """
        self._check_sample(x_t, context)
        sample = torch.cat([context.ego_pose.unsqueeze(1).to(x_t.dtype), x_t], dim=1)
        time = self._scaled_time(t, x_t.shape[0], x_t)
        return self.decoder(sample, time, context.cache, context.repeats)[:, 1:]

    def velocity_uncached(
        self, x_t: torch.Tensor, t: Union[torch.Tensor, float], context: SceneContext
    ) -> torch.Tensor:
        """Same as :meth:`velocity` but recomputing keys/values and the pooled context per row (reference path,
        the official way; used to test the cache)."""
        self._check_sample(x_t, context)
        sample = torch.cat([context.ego_pose.unsqueeze(1).to(x_t.dtype), x_t], dim=1)
        time = self._scaled_time(t, x_t.shape[0], x_t)
        kinematics = None
        if self.config.decoder_sees_ego_kinematics:
            mean, std = self.stats.tensors("ego_current_state", context.ego_state)
            kinematics = ((context.ego_state - mean) / std)[:, _KINEMATICS]
        return self.decoder.forward_uncached(sample, time, context.tokens, context.mask, kinematics)[:, 1:]

    def forward(self, features: FlowDriveFeatures, x_t: torch.Tensor, t: Union[torch.Tensor, float]) -> torch.Tensor:
        """``velocity(x_t, t, encode(features))`` (one noisy sample per scene, e.g. for training)."""
        return self.velocity(x_t, t, self.encode(features))
