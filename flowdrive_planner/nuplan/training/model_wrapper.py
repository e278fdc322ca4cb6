""":class:`FlowDriveModel`: the FlowDrive network as a devkit ``TorchModuleWrapper`` (``model=flow_drive_model``).

For the devkit's ``run_training`` (``LightningModuleWrapper``, unchanged) and its ``ml_planner``. Inputs are the
features of the three builders of :mod:`flowdrive_planner.feature_builders` (``flow_drive_neighbor_agents``,
``flow_drive_static_objects``, ``flow_drive_lanes``, sharing one scene conversion), assembled into the network input;
the target is the devkit's ``EgoTrajectoryTargetBuilder`` ``trajectory``: 40 poses (x [m], y [m], heading [rad]) at
0.1 s ... 4.0 s in the ego rear-axle frame of the current state, the frame of our features and of the official
training's ``ego_agent_future``.

**Why the forward pass returns the network instead of a loss input.** The devkit calls ``predictions =
model(features)`` and then ``objective.compute(predictions, targets, scenarios)``: the forward pass never sees the
targets, but the rectified-flow loss evaluates the decoder at ``x_t = (1 - t) z + t x``, built from the target ``x``.
Our trainer also augments the ego state *and* the target future together before encoding (the official
StatePerturbation), so even the encoding has to wait for the targets. So in training mode
:meth:`FlowDriveModel.forward` does no computation: it returns a :class:`FlowDriveFlowInput` (the batched raw features
and the network) under ``flow_drive_flow_input``, and
:class:`~flowdrive_planner.nuplan.training.flow_objective.FlowMatchingObjective` runs exactly our trainer's loss on it
(augment, normalize the future, encode, ``flow_matching_terms``). Everything runs inside
``LightningModuleWrapper.training_step``, i.e. inside the DDP-wrapped forward, so gradients are synchronised.

In eval mode (validation, ``ml_planner``) :meth:`FlowDriveModel.forward` encodes once and returns a devkit
``Trajectory`` (one Euler sample, ``[B, 40, 3]`` ego-frame poses) under ``trajectory`` for the devkit's metrics and
``MLPlanner``, plus the flow input with the encoding, so the validation loss is the same flow-matching loss.

The module's extra state (``get_extra_state``, key ``model._extra_state`` in the Lightning ``state_dict``) holds the
network config, the normalization statistics and the EMA (when :class:`FlowDriveEMACallback` attached one), so a
checkpoint rebuilds the network alone (:mod:`flowdrive_planner.nuplan.simulation.lightning_checkpoint`) and a resumed
run restores its EMA.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, cast

import torch
from nuplan.planning.simulation.trajectory.trajectory_sampling import TrajectorySampling
from nuplan.planning.training.modeling.torch_module_wrapper import TorchModuleWrapper
from nuplan.planning.training.modeling.types import FeaturesType, TargetsType
from nuplan.planning.training.preprocessing.features.abstract_model_feature import AbstractModelFeature
from nuplan.planning.training.preprocessing.features.trajectory import Trajectory
from nuplan.planning.training.preprocessing.target_builders.ego_trajectory_target_builder import (
    EgoTrajectoryTargetBuilder,
)

from flowdrive_planner.feature_builders.network_input import (
    FEATURE_NAMES,
    assemble_features,
    flow_drive_feature_builders,
)
from flowdrive_planner.features import FeatureConfig, FlowDriveFeatures
from flowdrive_planner.flow import ScheduleName, sample_candidates
from flowdrive_planner.model import FlowDriveNet, ModelConfig, SceneContext
from flowdrive_planner.model.ema import EMA
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import model_extra_state, parse_model_extra_state
from flowdrive_planner.planning.candidates import SamplingConfig, decode_candidates

__all__ = ["FEATURE_NAMES", "FLOW_INPUT_KEY", "TRAJECTORY_KEY", "FlowDriveFlowInput", "FlowDriveModel"]

TRAJECTORY_KEY = EgoTrajectoryTargetBuilder.get_feature_unique_name()  # "trajectory"
FLOW_INPUT_KEY = "flow_drive_flow_input"
_STEP_S = 0.1  # [s] between target poses (the features' and the network's 10 Hz)
# ModelConfig field <- FeatureConfig field: the feature layout the network is built for
_LAYOUT = {
    "num_agents": "num_agents",
    "history": "history_frames",
    "num_static": "num_static",
    "num_lanes": "num_lanes",
    "lane_points": "lane_points",
}


@dataclass
class FlowDriveFlowInput(AbstractModelFeature):
    """The prediction the flow-matching objective consumes: the batch and the network to evaluate on it.

    Not a tensor feature: it is never cached or collated (``serialize``, ``deserialize`` and ``unpack`` raise).

    Attributes:
        features: batched raw features ``[B, ...]`` (ego frame, SI units), as the forward pass received them.
        net: the network (gradients flow through it in training mode).
        training: True when produced in training mode (the objective augments and draws a fresh stream).
        context: the encoding of ``features`` (eval mode, reused by the objective), else None.
    """

    features: FlowDriveFeatures
    net: FlowDriveNet
    training: bool
    context: Optional[SceneContext] = None

    def to_feature_tensor(self) -> FlowDriveFlowInput:
        """Inherited: already tensors."""
        return self

    def to_device(self, device: torch.device) -> FlowDriveFlowInput:
        """Inherited: the features on ``device`` (the encoding is dropped; the network is not moved)."""
        return dataclasses.replace(self, features=self.features.to(device), context=None)

    def serialize(self) -> Dict[str, Any]:
        """Inherited: refuses (the flow input holds the network)."""
        raise ValueError("FlowDriveFlowInput: a prediction holding the network cannot be serialized or cached")

    @classmethod
    def deserialize(cls, data: Dict[str, Any]) -> FlowDriveFlowInput:
        """Inherited: refuses (see :meth:`serialize`)."""
        raise ValueError("FlowDriveFlowInput: a prediction holding the network cannot be deserialized")

    def unpack(self) -> List[AbstractModelFeature]:
        """Inherited: refuses (one network serves the whole batch)."""
        raise ValueError("FlowDriveFlowInput: cannot be unpacked into samples")


def _check_layout(config: ModelConfig, features: FeatureConfig) -> None:
    wrong = [
        f"network.{net}={getattr(config, net)} vs features.{feature}={getattr(features, feature)}"
        for net, feature in _LAYOUT.items()
        if getattr(config, net) != getattr(features, feature)
    ]
    if wrong:
        raise ValueError(f"FlowDriveModel: the network and the feature builders expect different layouts: {wrong}")


def _check_sampling(sampling: TrajectorySampling, config: ModelConfig) -> None:
    if sampling.num_poses != config.horizon or not math.isclose(float(sampling.interval_length), _STEP_S):
        raise ValueError(
            f"FlowDriveModel.future_trajectory_sampling: expected num_poses={config.horizon} (the "
            f"network's horizon) at interval_length={_STEP_S} s, got num_poses={sampling.num_poses}, "
            f"interval_length={sampling.interval_length}"
        )


class FlowDriveModel(TorchModuleWrapper):
    """FlowDrive for the devkit's training and ML planner (module docstring).

    Args:
        future_trajectory_sampling: the target and output poses (default: 40 poses at 0.1 s, the network's
            horizon; anything else is an error).
        network: :class:`ModelConfig` fields (None or missing fields: the official network).
        features: :class:`FeatureConfig` fields of the three feature builders (the layout must match ``network``).
        conversion: :class:`~flowdrive_planner.nuplan.simulation.convert.ConversionConfig` fields of their scene
            conversion.
        sampling_steps: Euler steps of the eval-mode sample.
        sampling_schedule: ``uniform`` or ``official`` (see :mod:`flowdrive_planner.flow.schedule`).
        sampling_seed: noise seed of the eval-mode sample (every call draws the same noise for a given batch size).
        sample_in_training: also return a ``trajectory`` in training mode (one no-grad Euler sample per batch,
            ``sampling_steps`` extra decoder passes) so that the devkit's displacement metrics can run on training
            batches; off by default.
    """

    def __init__(
        self,
        future_trajectory_sampling: Optional[TrajectorySampling] = None,
        network: Optional[Mapping[str, Any]] = None,
        features: Optional[Mapping[str, Any]] = None,
        conversion: Optional[Mapping[str, Any]] = None,
        sampling_steps: int = 8,
        sampling_schedule: str = "uniform",
        sampling_seed: int = 0,
        sample_in_training: bool = False,
    ) -> None:
        config = ModelConfig.from_dict(dict(network or {}))
        builders = flow_drive_feature_builders(features=features, conversion=conversion)
        _check_layout(config, builders[0].feature_config)
        if future_trajectory_sampling is None:
            future_trajectory_sampling = TrajectorySampling(num_poses=config.horizon, interval_length=_STEP_S)
        _check_sampling(future_trajectory_sampling, config)
        sampling = SamplingConfig(
            num_steps=sampling_steps, schedule=cast(ScheduleName, sampling_schedule)
        )  # validates both
        if isinstance(sampling_seed, bool) or not isinstance(sampling_seed, int):
            raise ValueError(f"FlowDriveModel.sampling_seed: expected an int, got {sampling_seed!r}")
        super().__init__(
            future_trajectory_sampling=future_trajectory_sampling,
            feature_builders=list(builders),
            target_builders=[EgoTrajectoryTargetBuilder(future_trajectory_sampling)],
        )
        self.net = FlowDriveNet(config)
        self.sampling = sampling
        self.sampling_seed = int(sampling_seed)
        self.sample_in_training = bool(sample_in_training)
        self._ema: Optional[EMA] = None
        self._pending_ema: Optional[Dict[str, Any]] = None

    # ----------------------------------------------------------------------------------------------------------------
    @property
    def ema(self) -> Optional[EMA]:
        """The EMA attached by :meth:`attach_ema` (None without the EMA callback)."""
        return self._ema

    def attach_ema(self, ema: EMA) -> None:
        """Keep ``ema`` (an EMA of :attr:`net`) in the extra state; an EMA state loaded before it is applied to it."""
        if self._pending_ema is not None:
            ema.load_state_dict(self._pending_ema)
            self._pending_ema = None
        self._ema = ema

    def get_extra_state(self) -> Dict[str, Any]:
        """Inherited from ``torch.nn.Module``: config, normalization and EMA (see the module docstring)."""
        return model_extra_state(self.net, self._ema)

    def set_extra_state(self, state: Any) -> None:
        """Inherited from ``torch.nn.Module``: check that ``state`` describes this network; keep its EMA.

        Raises:
            CheckpointError: not this extra state's format (or an invalid one).
            ValueError: a config / normalization other than this model's (the differing config fields are named).
        """
        config, stats, ema_state = parse_model_extra_state(state, "FlowDriveModel extra state")
        if config != self.net.config:
            ours, theirs = self.net.config.to_dict(), config.to_dict()
            differing = {key: (theirs[key], ours[key]) for key in ours if ours[key] != theirs[key]}
            raise ValueError(
                f"FlowDriveModel: the checkpoint's network config differs from this model's "
                f"(field: (checkpoint, model)): {differing}"
            )
        if stats.to_dict() != self.net.stats.to_dict():
            raise ValueError("FlowDriveModel: the checkpoint's normalization statistics differ from this model's")
        if ema_state is None:
            return
        if self._ema is not None:
            self._ema.load_state_dict(ema_state)
        else:
            self._pending_ema = ema_state

    # ----------------------------------------------------------------------------------------------------------------
    def _batch(self, features: FeaturesType) -> FlowDriveFeatures:
        if not isinstance(features, Mapping):
            raise ValueError(f"FlowDriveModel.forward: expected a feature dict, got {type(features).__name__}")
        try:
            return assemble_features(features).batched()
        except ValueError as error:
            raise ValueError(f"FlowDriveModel.forward: {error}") from error

    def sample(self, context: SceneContext) -> torch.Tensor:
        """One Euler sample per scene of ``context``: ego-frame poses ``[B, T, 3]`` (x [m], y [m], heading [rad])."""
        generator = torch.Generator().manual_seed(self.sampling_seed)
        config, steps = self.net.config, self.sampling.num_steps
        schedule = self.sampling.schedule
        normalized = sample_candidates(
            self.net,
            context,
            1,
            generator,
            "independent",
            steps,
            schedule,
            horizon=config.horizon,
            action_dim=config.action_dim,
            time_scale=config.time_scale,
        )[:, 0]
        return decode_candidates(normalized, self.net.state_normalizer)

    def forward(self, features: FeaturesType) -> TargetsType:
        """Inherited: training mode ``{flow_drive_flow_input}`` (plus ``trajectory`` with ``sample_in_training``);
        eval mode ``{trajectory: Trajectory [B, T, 3], flow_drive_flow_input}``."""
        batch = self._batch(features)
        if self.training:
            predictions: Dict[str, Any] = {FLOW_INPUT_KEY: FlowDriveFlowInput(batch, self.net, training=True)}
            if self.sample_in_training:
                with torch.no_grad():
                    predictions[TRAJECTORY_KEY] = Trajectory(data=self.sample(self.net.encode(batch)))
            return predictions
        context = self.net.encode(batch)
        return {
            TRAJECTORY_KEY: Trajectory(data=self.sample(context)),
            FLOW_INPUT_KEY: FlowDriveFlowInput(batch, self.net, training=False, context=context),
        }
