"""Observations of the closed-loop simulator: logged agents replayed (non-reactive) or the logged vehicles and
bicycles driven by their IDM behaviour against the simulated ego (reactive; pedestrians and parked vehicles stay
replayed, as in the devkit's IDM agents).

Both keep the track arrays over all frames; frames up to the current one are final.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from flowdrive_planner.scene import AgentTracks, AgentType, VehicleParameters
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.agents import Obstacles, PedestrianWalk, pedestrian_obstacles
from flowdrive_planner.world.synthetic.scenario import HISTORY_FRAMES, Scenario
from flowdrive_planner.world.synthetic.world import PEDESTRIAN_FORECAST_S, build_fleet, ego_obstacle, static_obstacles

__all__ = ["LogReplayAgents", "ReactiveAgents", "make_agents"]


class LogReplayAgents:
    """Non-reactive agents: the log, frame by frame."""

    reactive = False

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        log = scenario.agents
        self.track_ids = log.track_ids
        self.types = log.types
        self.poses = log.poses
        self.velocities = log.velocities
        self.sizes = log.sizes
        self.valid = log.valid

    def window(self, index: int, frames: int = HISTORY_FRAMES) -> AgentTracks:
        """Tracks over the ``frames`` frames ending at ``index`` (agents unseen in all of them dropped)."""
        first = max(0, index - frames + 1)
        valid = self.valid[:, first : index + 1]
        keep = np.flatnonzero(valid.any(axis=1))
        return AgentTracks(
            tuple(self.track_ids[i] for i in keep),
            self.types[keep],
            self.poses[keep, first : index + 1],
            self.velocities[keep, first : index + 1],
            self.sizes[keep, first : index + 1],
            valid[keep],
        )

    def step(self, index: int, ego_state: np.ndarray) -> None:
        """Advance from frame ``index`` to ``index + 1`` given the ego state ``[11]`` at ``index`` (no-op)."""
        del index, ego_state


class ReactiveAgents(LogReplayAgents):
    """Logged vehicles and bicycles re-driven by IDM from their logged state at scenario time 0."""

    reactive = True

    def __init__(self, scenario: Scenario, vehicle: Optional[VehicleParameters] = None) -> None:
        super().__init__(scenario)
        self.vehicle = vehicle if vehicle is not None else scenario.vehicle
        self.poses = scenario.agents.poses.copy()
        self.velocities = scenario.agents.velocities.copy()
        self.valid = scenario.agents.valid.copy()
        self.fleet = build_fleet(scenario.road_network, scenario.fleet_specs)
        start = scenario.start_index
        if self.fleet.count:
            state = scenario.fleet_state[start]
            self.fleet.s, self.fleet.v, self.fleet.a = state[:, 0].copy(), state[:, 1].copy(), state[:, 2].copy()
        self.rows = scenario.fleet_rows
        others = np.setdiff1d(np.arange(len(scenario.agents)), self.rows)
        types = scenario.agents.types
        self.parked_rows = others[types[others] == AgentType.VEHICLE]
        self.walker_rows = others[types[others] == AgentType.PEDESTRIAN]
        parked = [
            (
                scenario.agents.track_ids[r],
                tuple(scenario.agents.poses[r, start]),
                tuple(scenario.agents.sizes[r, start]),
            )
            for r in self.parked_rows
        ]
        self.fixed = static_obstacles(parked, scenario.static_objects)
        self.walkers = [
            PedestrianWalk(
                scenario.agents.track_ids[r], ((0.0, 0.0), (1.0, 0.0)), 1.0, 0.0, tuple(scenario.agents.sizes[r, 0])
            )
            for r in self.walker_rows
        ]
        # Future frames of the simulated rows are unknown until simulated.
        self.valid[self.rows, start + 1 :] = False

    def _walker_obstacles(self, index: int) -> Obstacles:
        """Pedestrians at frame ``index`` with their constant-velocity forecast rows."""
        rows = self.walker_rows
        return pedestrian_obstacles(
            self.walkers, self.poses[rows, index], self.velocities[rows, index], PEDESTRIAN_FORECAST_S
        )

    def step(self, index: int, ego_state: np.ndarray) -> None:
        fleet = self.fleet
        if not fleet.count:
            return
        poses = fleet.poses()
        movers = fleet.obstacles(poses)
        pose = ego_state[StateIndex.X : StateIndex.HEADING + 1]
        ego = ego_obstacle(pose, float(ego_state[StateIndex.VELOCITY_X]), self.vehicle)
        walkers = self._walker_obstacles(index)
        seen = Obstacles.concatenate([movers, ego, self.fixed, walkers])
        own_rows = np.full(fleet.count, -1, dtype=np.int64)
        active = np.flatnonzero(fleet.active)
        own_rows[active] = np.arange(active.size)
        time_s = float(self.scenario.time_s[index])
        fleet.step(0.1, seen, self.scenario.light_status[index], time_s, own_rows, poses[:, :2])
        new = fleet.poses()
        heading = new[:, 2]
        self.poses[self.rows, index + 1] = new
        self.velocities[self.rows, index + 1] = fleet.v[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
        self.valid[self.rows, index + 1] = fleet.active & (fleet.s >= 0.0)


def make_agents(scenario: Scenario, reactive: bool) -> LogReplayAgents:
    """Log replay (``reactive=False``) or IDM agents."""
    return ReactiveAgents(scenario) if reactive else LogReplayAgents(scenario)
