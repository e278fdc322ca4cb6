"""The learner with a shadow expert: a :class:`~flowdrive_planner.world.simulation.interface.SimPlanner` that
drives with the learner and, at chosen steps, records what the expert would do from the state the learner reached.

The expert is asked at **every** step, from the learner's state, and its trajectory is thrown away except at the
recorded steps. The rule-based expert is stateful (a planned lane change or overtake, once started, is remembered;
the lateral plan continues the previous one while the vehicle tracks it), so stepping it along the visited states
makes its memory follow the learner's drive, as if it had been driving from each state itself.

A recorded sample is what the exported training data holds (:mod:`flowdrive_planner.world.synthetic.export`): the
features of the scene the learner saw (the one feature path, ``build_features``) and the expert's plan at
t + 0.1 ... t + 4.0 s, in the ego frame of that state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from flowdrive_planner.features.build import build_features
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.world.simulation.interface import SimInput, SimPlanner, SimSetup, SimTrajectory
from flowdrive_planner.world.synthetic.export import FUTURE_STEPS
from flowdrive_planner.world.synthetic.scenario import STEP_S

__all__ = ["RelabelledSample", "ShadowExpertPlanner", "expert_label"]


@dataclass(frozen=True, eq=False)
class RelabelledSample:
    """One visited state with its expert label.

    Attributes:
        iteration: simulation step of the state (0 at scenario time 0).
        features: raw unbatched features of the scene the learner saw.
        future: ``[FUTURE_STEPS, 3]`` the expert's plan (x, y [m], heading [rad]) at 0.1 ... 4.0 s, ego frame.
    """

    iteration: int
    features: FlowDriveFeatures
    future: np.ndarray


def expert_label(advice: SimTrajectory, time_s: float, anchor: np.ndarray) -> np.ndarray:
    """``[FUTURE_STEPS, 3]``: ``advice`` at ``time_s + 0.1 ... time_s + 4.0`` s (the export's future steps, picked
    exactly where the plan has a pose at those times, interpolated otherwise) in the ego frame of the global
    rear-axle pose ``anchor [3]``.

    Raises:
        ValueError: the trajectory ends before ``time_s + 4.0`` s.
    """
    horizon = time_s + FUTURE_STEPS * STEP_S
    if advice.time_s[-1] < horizon - 1e-6:
        raise ValueError(
            f"expert_label: the expert's trajectory ends at {advice.time_s[-1]:.2f} s, the label needs "
            f"{FUTURE_STEPS} steps of {STEP_S} s from {time_s:.2f} s"
        )
    times = time_s + np.arange(1, FUTURE_STEPS + 1) * STEP_S
    return global_to_local_poses(advice.interpolate(times), np.asarray(anchor, dtype=np.float64))


class ShadowExpertPlanner(SimPlanner):
    """Drives with ``learner``; ``expert`` plans from the same input every step, and at the steps in
    ``record_iterations`` the features and the expert's label are kept in :attr:`samples`.

    Args:
        learner: the planner that drives (its trajectory is returned).
        expert: the planner that labels (for the embedded world: ``ExpertSimPlanner(scenario.intent)``).
        record_iterations: simulation steps to record.
        features: feature settings of the recorded samples (default: the defaults, as the export's).
    """

    def __init__(
        self,
        learner: SimPlanner,
        expert: SimPlanner,
        record_iterations: Sequence[int],
        features: Optional[FeatureConfig] = None,
    ) -> None:
        self.learner = learner
        self.expert = expert
        self.record_iterations = frozenset(int(i) for i in record_iterations)
        self.features = features if features is not None else FeatureConfig()
        self.samples: List[RelabelledSample] = []

    def name(self) -> str:
        return self.learner.name()

    def initialize(self, initialization: SimSetup) -> None:
        self.samples = []
        self.learner.initialize(initialization)
        self.expert.initialize(initialization)

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        advice = self.expert.compute_trajectory(planner_input)  # every step: the expert's memory follows the drive
        if planner_input.iteration in self.record_iterations:
            scene = planner_input.scene
            label = expert_label(advice, planner_input.time_s, scene.ego.pose)
            self.samples.append(RelabelledSample(planner_input.iteration, build_features(scene, self.features), label))
        return self.learner.compute_trajectory(planner_input)
