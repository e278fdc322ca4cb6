""":class:`FlowMatchingObjective`: our rectified-flow training loss as a devkit ``AbstractObjective``.

It consumes the :class:`~flowdrive_planner.nuplan.training.model_wrapper.FlowDriveFlowInput` that
:class:`~flowdrive_planner.nuplan.training.model_wrapper.FlowDriveModel` returns (see that module for why the network is
evaluated here and not in the forward pass) and the devkit's ``trajectory`` target ``[B, 40, 3]`` (x [m], y [m],
heading [rad], ego frame). Per batch it runs the steps of our trainer's ``Trainer.loss``:

1. training mode only: ego-state augmentation of features and future together
   (:func:`~flowdrive_planner.training.augmentation.augment`, the official StatePerturbation);
2. the future as normalized (x, y, cos, sin) (``future_to_state`` and the network's ``state_normalizer``);
3. :func:`~flowdrive_planner.flow.loss.flow_matching_terms`: ``t`` on the official 2000-point grid (or uniform),
   then ``z ~ N(0, I)``, ``x_t = (1 - t) z + t x``, the velocity target ``x - z`` and the plain MSE.

Random streams (per-call ``torch.Generator`` on the CPU, as in our trainer): training draws (augmentation, ``t``,
``z``) come from one stream per process, seeded by ``(seed, rank)``; validation draws are seeded by the batch's
scenario tokens (in order), so the same validation batch always gets the same draws (a scenario's draws still depend
on which batch, and where in it, it lands). The training stream is not saved in Lightning checkpoints: a resumed run
continues with a fresh stream.

The devkit's ``scenario_type_loss_weighting`` multiplies each sample's squared errors (types without an entry weigh
1, the devkit's convention); with all weights 1 the result is our loss exactly.
"""

from __future__ import annotations

import zlib
from typing import Any, Dict, List, Mapping, Optional, cast

import numpy as np
import torch
from nuplan.planning.training.modeling.objectives.abstract_objective import AbstractObjective
from nuplan.planning.training.modeling.objectives.scenario_weight_utils import extract_scenario_type_weight
from nuplan.planning.training.modeling.types import FeaturesType, ScenarioListType, TargetsType
from nuplan.planning.training.preprocessing.features.trajectory import Trajectory

from flowdrive_planner.flow.loss import FlowMatchingTerms, flow_matching_terms
from flowdrive_planner.flow.path import TimeSampling
from flowdrive_planner.nuplan.training.model_wrapper import FLOW_INPUT_KEY, TRAJECTORY_KEY, FlowDriveFlowInput
from flowdrive_planner.training.augmentation import AugmentationConfig, augment
from flowdrive_planner.training.distributed import DistInfo
from flowdrive_planner.training.trainer import future_to_state
from flowdrive_planner.validation import known_fields

__all__ = ["FlowMatchingObjective"]

_TIME_SAMPLING = ("grid", "uniform")


class FlowMatchingObjective(AbstractObjective):
    """The flow-matching loss of :class:`FlowDriveModel` predictions (module docstring).

    Args:
        scenario_type_loss_weighting: scenario type -> loss weight (the devkit passes it; missing types weigh 1).
        weight: factor on the loss (the devkit's convention for combining objectives).
        time_sampling: ``grid`` (official: ``t = k / time_scale``, ``k`` uniform in ``{0, ..., time_scale - 1}``)
            or ``uniform`` (``t ~ U[0, 1)``).
        seed: seed of the random streams.
        augmentation: :class:`AugmentationConfig` fields (None: the official augmentation; ``enabled: false``
            switches it off).
    """

    def __init__(
        self,
        scenario_type_loss_weighting: Optional[Mapping[str, float]] = None,
        weight: float = 1.0,
        time_sampling: str = "grid",
        seed: int = 0,
        augmentation: Optional[Mapping[str, Any]] = None,
    ) -> None:
        if time_sampling not in _TIME_SAMPLING:
            raise ValueError(
                f"FlowMatchingObjective.time_sampling: expected one of {_TIME_SAMPLING}, got {time_sampling!r}"
            )
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"FlowMatchingObjective.seed: expected an int, got {seed!r}")
        values = known_fields(AugmentationConfig, dict(augmentation or {}))
        for name in ("low", "high"):
            if name in values:
                values[name] = tuple(float(v) for v in values[name])
        self._augmentation = AugmentationConfig(**values)
        self._weights = {str(k): float(v) for k, v in dict(scenario_type_loss_weighting or {}).items()}
        self._weight = float(weight)
        self._time_sampling = cast(TimeSampling, time_sampling)  # checked above
        self._seed = int(seed)
        self._generator: Optional[torch.Generator] = None

    def __getstate__(self) -> Dict[str, Any]:
        """Picklable (Lightning 1.x pickles objectives into checkpoints): the stream as its state tensor."""
        state = dict(self.__dict__)
        state["_generator"] = None if self._generator is None else self._generator.get_state()
        return state

    def __setstate__(self, state: Dict[str, Any]) -> None:
        generator_state = state.pop("_generator", None)
        self.__dict__.update(state)
        self._generator = None
        if generator_state is not None:
            self._generator = torch.Generator()
            self._generator.set_state(generator_state)

    # ----------------------------------------------------------------------------------------------------------------
    def name(self) -> str:
        """Inherited: the name the devkit logs the loss under (``objectives/{train,val}_flow_matching_objective``)."""
        return "flow_matching_objective"

    def get_list_of_required_target_types(self) -> List[str]:
        """Inherited: the devkit's ego trajectory target."""
        return [TRAJECTORY_KEY]

    @property
    def augmentation(self) -> AugmentationConfig:
        """The training-mode augmentation settings."""
        return self._augmentation

    def training_generator(self) -> torch.Generator:
        """This process's training stream (created on first use from ``(seed, rank)``)."""
        if self._generator is None:
            seed = int(np.random.SeedSequence([self._seed, DistInfo.current().rank]).generate_state(1, np.uint64)[0])
            self._generator = torch.Generator().manual_seed(seed)
        return self._generator

    def validation_generator(self, scenarios: ScenarioListType) -> torch.Generator:
        """A stream seeded by ``seed`` and the batch's scenario tokens (the same batch always gets the same draws)."""
        tokens = "|".join(str(getattr(scenario, "token", "")) for scenario in scenarios)
        seed = int(np.random.SeedSequence([self._seed, zlib.crc32(tokens.encode())]).generate_state(1, np.uint64)[0])
        return torch.Generator().manual_seed(seed)

    def terms(
        self,
        flow_input: FlowDriveFlowInput,
        future: torch.Tensor,
        generator: Optional[torch.Generator] = None,
        noise: Optional[torch.Tensor] = None,
        t: Optional[torch.Tensor] = None,
    ) -> FlowMatchingTerms:
        """The unweighted loss terms of one batch (steps 1-3 of the module docstring).

        Args:
            flow_input: the model's prediction.
            future: the target poses ``[B, T, 3]`` (x [m], y [m], heading [rad]).
            generator: the stream for augmentation, ``t`` and ``z`` (in that order).
            noise: fixed ``z [B, T, 4]`` instead of a draw.
            t: fixed flow times ``[B]`` instead of a draw.
        """
        features, net = flow_input.features, flow_input.net
        if not isinstance(future, torch.Tensor) or future.dim() != 3 or future.shape[0] != features.batch_size:
            shape = list(future.shape) if isinstance(future, torch.Tensor) else type(future).__name__
            raise ValueError(
                f"FlowMatchingObjective: target {TRAJECTORY_KEY!r} expected shape "
                f"[{features.batch_size}, T, 3], got {shape}"
            )
        future = future.to(device=features.device, dtype=features.ego_current_state.dtype)
        context = flow_input.context
        if flow_input.training:
            augmented = augment(features, future, self._augmentation, generator)
            features, future, context = augmented.features, augmented.future, None
        x_data = net.state_normalizer.normalize(future_to_state(future))
        if context is None:
            context = net.encode(features)
        return flow_matching_terms(
            net,
            context,
            x_data,
            generator,
            self._time_sampling,
            net.config.time_scale,
            noise,
            t,
        )

    def compute(self, predictions: FeaturesType, targets: TargetsType, scenarios: ScenarioListType) -> torch.Tensor:
        """Inherited: ``weight`` x the flow-matching loss of the batch (scalar)."""
        flow_input = predictions.get(FLOW_INPUT_KEY)
        if not isinstance(flow_input, FlowDriveFlowInput):
            raise ValueError(
                f"FlowMatchingObjective: expected a FlowDriveFlowInput prediction under "
                f"{FLOW_INPUT_KEY!r} (model=flow_drive_model), got {sorted(predictions)}"
            )
        target = cast(Trajectory, targets[TRAJECTORY_KEY])
        future = torch.as_tensor(target.data)
        scenarios = list(scenarios or [])
        generator = self.training_generator() if flow_input.training else self.validation_generator(scenarios)
        terms = self.terms(flow_input, future, generator)
        loss = terms.loss
        if self._weights and scenarios:
            weights = extract_scenario_type_weight(scenarios, self._weights, device=loss.device)
            if bool((weights != 1.0).any()):
                loss = torch.mean((terms.prediction - terms.target) ** 2 * weights.to(loss.dtype)[:, None, None])
        return self._weight * loss
