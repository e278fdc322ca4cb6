"""FlowDrive (``FlowDriveCore``) behind the simulator's planner interface, for ``--planner flowdrive`` and
``--planner flowdrive_star`` (options: ``checkpoint``, ``checkpoint_format`` = flowdrive | official, ``seed``).
Without a checkpoint the network shipped in the package is used (:mod:`flowdrive_planner.weights`)."""

from __future__ import annotations

from functools import lru_cache
from typing import Mapping

from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.planning.core import CoreConfig, FlowDriveCore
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
    """

    def __init__(self, core: FlowDriveCore, seed: int = 0, label: str = "flowdrive") -> None:
        self.core = core
        self.seed = int(seed)
        self.label = label

    def name(self) -> str:
        return self.label

    def initialize(self, initialization: SimSetup) -> None:
        del initialization
        self.core.reset()

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        generator = step_generator(self.seed, planner_input.iteration)
        plan = self.core.plan(planner_input.scene, generator)
        candidates = None
        if plan.candidates is not None:
            candidates = local_to_global_poses(plan.candidates, planner_input.scene.ego.pose)
        return SimTrajectory(planner_input.time_s + plan.times_s, plan.poses, candidates)


@lru_cache(maxsize=4)
def _core(checkpoint: str, checkpoint_format: str, mode: str) -> FlowDriveCore:
    """One core per process and setting (the network is loaded once)."""
    return FlowDriveCore.from_checkpoint(checkpoint, CoreConfig(mode=mode), checkpoint_format=checkpoint_format)  # type: ignore[arg-type]


def flowdrive_planner(mode: str, options: Mapping[str, str]) -> FlowDriveSimPlanner:
    """A FlowDrive planner in ``mode`` ("flowdrive" | "flowdrive_star") from ``options["checkpoint"]``."""
    checkpoint = options.get("checkpoint")
    if not checkpoint:
        if options.get("checkpoint_format", "flowdrive") != "flowdrive":
            raise ValueError(f"planner {mode}: --checkpoint-format {options['checkpoint_format']} needs --checkpoint")
        from flowdrive_planner.weights import embedded_checkpoint

        checkpoint = str(embedded_checkpoint())
    core = _core(str(checkpoint), str(options.get("checkpoint_format", "flowdrive")), mode)
    return FlowDriveSimPlanner(core, int(options.get("seed", 0)), mode)
