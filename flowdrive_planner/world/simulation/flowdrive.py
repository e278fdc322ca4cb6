"""FlowDrive (``FlowDriveCore``) behind the simulator's planner interface, for ``--planner flowdrive`` and
``--planner flowdrive_star`` (options: ``checkpoint``, ``checkpoint_format`` = flowdrive | official, ``seed``,
``core`` = a planner-step preset name or YAML path, ``core_set`` = a JSON list of ``key=value`` overrides).
Without a checkpoint the network shipped in the package is used (:mod:`flowdrive_planner.weights`)."""

from __future__ import annotations

import json
from typing import Dict, List, Mapping

from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.model.loading import load_network
from flowdrive_planner.planning.core import FlowDriveCore
from flowdrive_planner.planning.presets import load_core_config
from flowdrive_planner.planning.seeding import step_generator
from flowdrive_planner.world.simulation.interface import (
    SimInput,
    SimPlanner,
    SimSetup,
    SimTrajectory,
)

__all__ = ["FlowDriveSimPlanner", "flowdrive_planner"]


class FlowDriveSimPlanner(SimPlanner):
    """A :class:`FlowDriveCore` step per call; the sampling noise of step ``i`` is seeded with ``(seed, i)``.

    Args:
        core: the planning core (reset at ``initialize``).
        seed: noise seed of the scenario.
        label: name in tables.

    Attributes:
        stage_timings_ms: per call since ``initialize``, the core's ``Plan.timings_ms`` (stage -> wall ms;
            :data:`~flowdrive_planner.planning.stages.CORE_STAGES` and ``total``;
            :func:`~flowdrive_planner.planning.stages.stage_series` makes per-stage arrays of them).
        chosen_sources: per call since ``initialize``, what was driven (``Plan.chosen_source``: ``sampled``,
            ``copy``, ``idm``, ``brake``, ``previous``, ``emergency_brake`` or ``fallback``).
    """

    def __init__(self, core: FlowDriveCore, seed: int = 0, label: str = "flowdrive") -> None:
        self.core = core
        self.seed = int(seed)
        self.label = label
        self.stage_timings_ms: List[Dict[str, float]] = []
        self.chosen_sources: List[str] = []

    def name(self) -> str:
        return self.label

    def initialize(self, initialization: SimSetup) -> None:
        del initialization
        self.core.reset()
        self.stage_timings_ms = []
        self.chosen_sources = []

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        generator = step_generator(self.seed, planner_input.iteration)
        plan = self.core.plan(planner_input.scene, generator)
        self.stage_timings_ms.append(plan.timings_ms)
        self.chosen_sources.append(plan.chosen_source)
        candidates, scores = None, None
        if plan.candidates is not None:
            candidates = local_to_global_poses(plan.candidates, planner_input.scene.ego.pose)
            if plan.scores is not None and plan.scores.shape == (candidates.shape[0],):
                scores = plan.scores
        return SimTrajectory(planner_input.time_s + plan.times_s, plan.poses, candidates, scores)


def flowdrive_planner(mode: str, options: Mapping[str, str]) -> FlowDriveSimPlanner:
    """A FlowDrive planner in ``mode`` ("flowdrive" | "flowdrive_star") around the network of
    ``options["checkpoint"]`` (default: the shipped model), loaded once per process."""
    checkpoint = options.get("checkpoint") or None
    checkpoint_format = str(options.get("checkpoint_format", "flowdrive"))
    if checkpoint is None and checkpoint_format != "flowdrive":
        raise ValueError(f"planner {mode}: --checkpoint-format {checkpoint_format} needs --checkpoint")
    overrides = json.loads(options.get("core_set") or "[]")
    if not (isinstance(overrides, list) and all(isinstance(item, str) for item in overrides)):
        raise ValueError(
            f"planner {mode}: option core_set expected a JSON list of key=value strings, got {overrides!r}"
        )
    config = load_core_config(options.get("core") or "default", overrides, mode)
    net = load_network(checkpoint, checkpoint_format)
    return FlowDriveSimPlanner(FlowDriveCore(net, config), int(options.get("seed", 0)), mode)
