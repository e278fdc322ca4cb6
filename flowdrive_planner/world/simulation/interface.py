"""The planner interface of the embedded closed-loop simulator: one instance per scenario, ``initialize`` once with
the map, route and goal, then ``compute_trajectory`` every 0.1 s from a history buffer (2 s of ego states and
observations) and the current traffic lights.

It follows the devkit's ``AbstractPlanner`` in spirit but has its own names (:class:`SimPlanner`,
:class:`SimSetup`, :class:`SimInput`, :class:`SimTrajectory`), so that the devkit's names keep their devkit meaning.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.scene import MapView, Scene
from flowdrive_planner.validation import check_array

__all__ = ["SimInput", "SimPlanner", "SimSetup", "SimTrajectory"]


@dataclass(frozen=True, eq=False)
class SimSetup:
    """What a planner receives once per scenario.

    Attributes:
        map: the map view (lanes, connectors, drivable area).
        route_roadblock_ids: mission route, in driving order.
        mission_goal: ``[3]`` goal pose (x, y, heading), far ahead on the route.
        road_network: the synthetic :class:`~flowdrive_planner.world.synthetic.road_network.RoadNetwork` when
            simulating the embedded world (crosswalks, signal plans, lane neighbours), else None.
    """

    map: MapView
    route_roadblock_ids: Tuple[str, ...]
    mission_goal: np.ndarray
    road_network: Optional[object] = None


@dataclass(frozen=True, eq=False)
class SimInput:
    """What a planner receives at every step.

    Attributes:
        iteration: step index (0 at scenario time 0).
        time_s: current time [s].
        scene: the scene with the history buffer (21 frames of ego and agents, current lights and statics).
        ego_state: ``[11]`` current ego state (:class:`~flowdrive_planner.state_index.StateIndex` order).
    """

    iteration: int
    time_s: float
    scene: Scene
    ego_state: np.ndarray


@dataclass(frozen=True, eq=False)
class SimTrajectory:
    """A planned trajectory of global rear-axle poses with times (first pose = now).

    Attributes:
        time_s: ``[T]`` strictly increasing times [s], ``T >= 2``.
        poses: ``[T, 3]`` global rear-axle poses (x [m], y [m], heading [rad]).
        candidates: optional ``[K, T', 3]`` global poses of alternatives (rendering only).
        candidate_scores: optional ``[K]`` scores of ``candidates`` in [0, 1] (rendering and recording only; needs
            ``candidates``).
    """

    time_s: np.ndarray
    poses: np.ndarray
    candidates: Optional[np.ndarray] = None
    candidate_scores: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        times = check_array("SimTrajectory.time_s", self.time_s, (None,))
        if times.shape[0] < 2 or not np.all(np.diff(times) > 0):
            raise ValueError(
                f"SimTrajectory.time_s: expected >= 2 strictly increasing times, got {times.tolist()[:5]}..."
            )
        object.__setattr__(self, "time_s", times)
        object.__setattr__(self, "poses", check_array("SimTrajectory.poses", self.poses, (times.shape[0], 3)))
        if self.candidates is not None:
            object.__setattr__(
                self, "candidates", check_array("SimTrajectory.candidates", self.candidates, (None, None, 3))
            )
        if self.candidate_scores is not None:
            if self.candidates is None:
                raise ValueError("SimTrajectory.candidate_scores: expected candidates with the scores, got none")
            shape = (self.candidates.shape[0],)
            scores = check_array("SimTrajectory.candidate_scores", self.candidate_scores, shape)
            object.__setattr__(self, "candidate_scores", scores)

    def interpolate(self, times_s: np.ndarray) -> np.ndarray:
        """Poses ``[n, 3]`` at ``times_s`` (linear in x, y and unwrapped heading; held beyond the last time)."""
        times = np.clip(np.asarray(times_s, dtype=np.float64), self.time_s[0], self.time_s[-1])
        heading = np.unwrap(self.poses[:, 2])
        x = np.interp(times, self.time_s, self.poses[:, 0])
        y = np.interp(times, self.time_s, self.poses[:, 1])
        return np.stack([x, y, wrap_angle(np.interp(times, self.time_s, heading))], -1)


class SimPlanner(ABC):
    """Base class of closed-loop planners (one instance per scenario)."""

    @abstractmethod
    def name(self) -> str:
        """A short name for tables."""

    @abstractmethod
    def initialize(self, initialization: SimSetup) -> None:
        """Receive the map, route and goal (called once, before the first step)."""

    @abstractmethod
    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        """Plan from the current history buffer."""
