"""PDM-Closed (:class:`~flowdrive_planner.planning.pdm_closed.PdmClosedCore`) behind the simulator's planner
interface, for ``--planner pdm_closed``.

It plans from the scene alone (ego, agents, static objects, lights, the map view and the route roadblock ids),
like a devkit planner: the synthetic road network, the expert and the scenario's intent are not used.
"""

from __future__ import annotations

from typing import Mapping, Optional

from flowdrive_planner.planning.pdm_closed import PdmClosedCore
from flowdrive_planner.world.simulation.interface import SimInput, SimPlanner, SimSetup, SimTrajectory

__all__ = ["PdmClosedSimPlanner", "pdm_closed_planner"]


class PdmClosedSimPlanner(SimPlanner):
    """A :class:`PdmClosedCore` step per call (the core is reset at ``initialize``); the scored proposals are
    returned as the trajectory's candidates (for rendering)."""

    def __init__(self, core: Optional[PdmClosedCore] = None) -> None:
        self.core = core if core is not None else PdmClosedCore()

    def name(self) -> str:
        return "pdm_closed"

    def initialize(self, initialization: SimSetup) -> None:
        del initialization  # the scene carries the map and the route
        self.core.reset()

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        plan = self.core.plan(planner_input.scene)
        scores = plan.scores
        if plan.proposals is None or scores is None or scores.shape != (plan.proposals.shape[0],):
            scores = None
        return SimTrajectory(planner_input.time_s + plan.times_s, plan.poses, plan.proposals, scores)


def pdm_closed_planner(scenario: object, options: Mapping[str, str]) -> PdmClosedSimPlanner:
    """The ``pdm_closed`` registry factory (no options)."""
    del scenario, options
    return PdmClosedSimPlanner()
