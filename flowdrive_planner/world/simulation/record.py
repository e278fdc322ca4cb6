"""Recorded closed-loop runs: one compressed ``.npz`` per scenario (``DIR/<token>.npz``), enough to draw any frame
without simulating again.

A record keeps what the simulation produced: the ego states, every agent's poses, velocities, sizes and valid
flags, the light states, the chosen plan of every step and, where the planner returns them (FlowDrive*,
PDM-Closed), every candidate with its score; plus the scenario's seed, type and map style, so that the map and
the log history are regenerated with :func:`~flowdrive_planner.world.synthetic.scenarios.generate_scenario` instead
of stored, and the infractions of the score. Candidates are stored relative to the ego position of their step in
float16 (a few cm at 80 m: they are for pictures); everything else keeps its float64 values, so that
:func:`replay_scene` gives the scene the planner saw. Records written before map styles existed have no
``map_style`` in their meta and are read as ``standard`` (the only style there was).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from flowdrive_planner.atomic_files import atomic_write_bytes
from flowdrive_planner.scene import AgentTracks, Scene
from flowdrive_planner.world.simulation.closed_loop import SimulationResult, scene_at
from flowdrive_planner.world.simulation.failures import Infraction
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE
from flowdrive_planner.world.synthetic.scenario import STEP_S, Scenario

__all__ = [
    "RECORD_VERSION",
    "RunRecord",
    "read_record",
    "record_from_result",
    "record_path",
    "replay_scene",
    "write_record",
]

RECORD_VERSION = 1
"""Format version written into every record (``meta.version``); :func:`read_record` refuses other versions."""


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One recorded scenario (``S`` simulated steps, ``N`` agents, ``n`` signalled lanes).

    Attributes:
        token / scenario_type / seed / map_style: the scenario (``generate_scenario(seed, scenario_type,
            map_style)`` regenerates it).
        planner / reactive: who drove and the agent mode.
        time_s: ``[S+1]`` times [s].
        ego: ``[S+1, 11]`` ego states (StateIndex order).
        agents: every agent over the ``S+1`` frames (``SimulationResult.agents``).
        light_lane_ids: ``[n]`` signalled lane ids.
        light_status: ``[S+1, n]`` TrafficLightStatus values.
        plan_time_s: ``[S, P]`` planned times [s], NaN after ``plan_length[s]``.
        plan_poses: ``[S, P, 3]`` chosen plans (global rear-axle poses), NaN after ``plan_length[s]``.
        plan_length: ``[S]`` poses of each step's plan.
        candidates: ``[S, K, C, 3]`` global candidate poses (float32 from the float16 store), NaN where a step has
            fewer; None when the planner returned none.
        candidate_count: ``[S]`` candidates of each step (0 where none).
        candidate_scores: ``[S, K]`` candidate scores in [0, 1], NaN where unscored; None when never scored.
        infractions: the score's infractions (time order); empty when not scored.
        score: the scenario score; None when not scored.
        map_style: the scenario's map style (``standard`` for records without one).
    """

    token: str
    scenario_type: str
    seed: int
    planner: str
    reactive: bool
    time_s: np.ndarray
    ego: np.ndarray
    agents: AgentTracks
    light_lane_ids: Tuple[str, ...]
    light_status: np.ndarray
    plan_time_s: np.ndarray
    plan_poses: np.ndarray
    plan_length: np.ndarray
    candidates: Optional[np.ndarray]
    candidate_count: np.ndarray
    candidate_scores: Optional[np.ndarray]
    infractions: Tuple[Infraction, ...] = ()
    score: Optional[float] = None
    map_style: str = DEFAULT_MAP_STYLE

    @property
    def steps(self) -> int:
        """``S``, the simulated (planned) steps."""
        return int(self.plan_length.shape[0])

    def step_of(self, time_s: float) -> int:
        """The step at scenario time ``time_s`` [s] (nearest 0.1 s).

        Raises:
            ValueError: a time outside the planned steps.
        """
        step = round((float(time_s) - float(self.time_s[0])) / STEP_S)
        if not 0 <= step < self.steps:
            last = float(self.time_s[0]) + (self.steps - 1) * STEP_S
            raise ValueError(f"time: expected a recorded time in [{self.time_s[0]:.1f}, {last:.1f}] s, got {time_s}")
        return step

    def plan(self, step: int) -> np.ndarray:
        """``[T, 3]`` the chosen plan of ``step``."""
        return self.plan_poses[step, : int(self.plan_length[step])]

    def step_candidates(self, step: int) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
        """``([k, C, 3], [k])`` the candidates of ``step`` and their scores (NaN: unscored); ``(None, None)`` when
        the step has none; scores None when the record has none."""
        count = int(self.candidate_count[step])
        if self.candidates is None or count == 0:
            return None, None
        scores = None if self.candidate_scores is None else self.candidate_scores[step, :count]
        return self.candidates[step, :count], scores

    def simulation_result(self) -> SimulationResult:
        """The run as a :class:`SimulationResult` (no plans, zero planner times)."""
        return SimulationResult(
            token=self.token,
            scenario_type=self.scenario_type,
            planner=self.planner,
            reactive=self.reactive,
            time_s=self.time_s,
            ego=self.ego,
            agents=self.agents,
            plans=(),
            planner_time_s=np.zeros(self.steps),
        )


def record_path(directory: Union[str, Path], token: str) -> Path:
    """``directory/<token>.npz``."""
    return Path(directory) / f"{token}.npz"


def _padded(rows: Sequence[np.ndarray], shape: Tuple[int, ...], dtype: type) -> np.ndarray:
    out: np.ndarray = np.full(shape, np.nan, dtype=dtype)
    for i, row in enumerate(rows):
        index: Tuple[Union[int, slice], ...] = (i, *(slice(0, n) for n in row.shape))
        out[index] = row
    return out


def record_from_result(
    result: SimulationResult,
    scenario: Scenario,
    infractions: Sequence[Infraction] = (),
    score: Optional[float] = None,
) -> RunRecord:
    """The record of ``result`` (simulated on ``scenario`` with ``SimulationConfig(record_plans=True)``).

    Raises:
        ValueError: ``result`` without one plan per step.
    """
    steps = result.ego.shape[0] - 1
    if len(result.plans) != steps:
        raise ValueError(
            f"record_from_result: expected {steps} recorded plans (SimulationConfig(record_plans=True)), "
            f"got {len(result.plans)}"
        )
    plans = result.plans
    length = np.array([p.poses.shape[0] for p in plans], dtype=np.int64)
    width = int(length.max())
    plan_time = _padded([p.time_s for p in plans], (steps, width), np.float64)
    plan_poses = _padded([p.poses for p in plans], (steps, width, 3), np.float64)
    count = np.array([0 if p.candidates is None else p.candidates.shape[0] for p in plans], dtype=np.int64)
    candidates, scores = None, None
    if count.any():
        k = int(count.max())
        c = max(p.candidates.shape[1] for p in plans if p.candidates is not None)
        origin = np.zeros((steps, 1, 1, 3))
        origin[:, 0, 0, :2] = result.ego[:-1, :2]
        rows = [np.zeros((0, 0, 3)) if p.candidates is None else p.candidates for p in plans]
        local = _padded(rows, (steps, k, c, 3), np.float64) - origin
        candidates = (local.astype(np.float16).astype(np.float32) + origin).astype(np.float32)
        if any(p.candidate_scores is not None for p in plans):
            score_rows = [np.zeros(0) if p.candidate_scores is None else p.candidate_scores for p in plans]
            scores = _padded(score_rows, (steps, k), np.float32)
    start = scenario.start_index
    return RunRecord(
        token=result.token,
        scenario_type=result.scenario_type,
        seed=int(scenario.seed),
        planner=result.planner,
        reactive=bool(result.reactive),
        time_s=np.asarray(result.time_s, dtype=np.float64),
        ego=np.asarray(result.ego, dtype=np.float64),
        agents=result.agents,
        light_lane_ids=tuple(scenario.road_network.signals.lane_ids),
        light_status=np.asarray(scenario.light_status[start : start + steps + 1], dtype=np.int8),
        plan_time_s=plan_time,
        plan_poses=plan_poses,
        plan_length=length,
        candidates=candidates,
        candidate_count=count,
        candidate_scores=scores,
        infractions=tuple(infractions),
        score=None if score is None else float(score),
        map_style=scenario.map_style,
    )


def _meta(record: RunRecord) -> Dict[str, object]:
    return {
        "version": RECORD_VERSION,
        "token": record.token,
        "scenario_type": record.scenario_type,
        "seed": record.seed,
        "map_style": record.map_style,
        "planner": record.planner,
        "reactive": record.reactive,
        "score": record.score,
        "agent_ids": list(record.agents.track_ids),
        "light_lane_ids": list(record.light_lane_ids),
        "infractions": [[i.kind, i.time_s, i.ego_speed_mps, i.other_id, i.other_type] for i in record.infractions],
    }


def write_record(path: Union[str, Path], record: RunRecord) -> Path:
    """Write ``record`` as a compressed ``.npz`` at ``path`` (atomically; parent folders created)."""
    arrays: Dict[str, np.ndarray] = {
        "meta": np.array(json.dumps(_meta(record))),
        "time_s": record.time_s,
        "ego": record.ego,
        "agent_types": np.asarray(record.agents.types),
        "agent_poses": np.asarray(record.agents.poses),
        "agent_velocities": np.asarray(record.agents.velocities),
        "agent_sizes": np.asarray(record.agents.sizes),
        "agent_valid": np.asarray(record.agents.valid, dtype=bool),
        "light_status": record.light_status,
        "plan_time_s": record.plan_time_s,
        "plan_poses": record.plan_poses,
        "plan_length": record.plan_length,
        "candidate_count": record.candidate_count,
    }
    if record.candidates is not None:
        origin = np.zeros((record.steps, 1, 1, 3))
        origin[:, 0, 0, :2] = record.ego[:-1, :2]
        arrays["candidates_local"] = (record.candidates.astype(np.float64) - origin).astype(np.float16)
    if record.candidate_scores is not None:
        arrays["candidate_scores"] = record.candidate_scores.astype(np.float32)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(target, buffer.getvalue())
    return target


def read_record(path: Union[str, Path]) -> RunRecord:
    """The record written by :func:`write_record` at ``path``.

    Raises:
        OSError: no such file.
        ValueError: not a record of this format version.
    """
    with np.load(Path(path), allow_pickle=False) as data:
        if "meta" not in data.files:
            raise ValueError(f"read_record({str(path)!r}): not a flowdrive run record (no meta)")
        meta = json.loads(str(data["meta"]))
        if meta.get("version") != RECORD_VERSION:
            raise ValueError(
                f"read_record({str(path)!r}): expected record version {RECORD_VERSION}, got {meta.get('version')}"
            )
        arrays = {name: data[name] for name in data.files if name != "meta"}
    steps = int(arrays["plan_length"].shape[0])
    candidates = None
    if "candidates_local" in arrays:
        origin = np.zeros((steps, 1, 1, 3))
        origin[:, 0, 0, :2] = arrays["ego"][:-1, :2]
        candidates = (arrays["candidates_local"].astype(np.float64) + origin).astype(np.float32)
    infractions: List[Infraction] = [Infraction(*row) for row in meta["infractions"]]
    return RunRecord(
        token=str(meta["token"]),
        scenario_type=str(meta["scenario_type"]),
        seed=int(meta["seed"]),
        planner=str(meta["planner"]),
        reactive=bool(meta["reactive"]),
        time_s=arrays["time_s"],
        ego=arrays["ego"],
        agents=AgentTracks(
            tuple(meta["agent_ids"]),
            arrays["agent_types"],
            arrays["agent_poses"],
            arrays["agent_velocities"],
            arrays["agent_sizes"],
            arrays["agent_valid"],
        ),
        light_lane_ids=tuple(meta["light_lane_ids"]),
        light_status=arrays["light_status"],
        plan_time_s=arrays["plan_time_s"],
        plan_poses=arrays["plan_poses"],
        plan_length=arrays["plan_length"],
        candidates=candidates,
        candidate_count=arrays["candidate_count"],
        candidate_scores=arrays.get("candidate_scores"),
        infractions=tuple(infractions),
        score=None if meta["score"] is None else float(meta["score"]),
        map_style=str(meta.get("map_style", DEFAULT_MAP_STYLE)),
    )


def replay_scene(record: RunRecord, scenario: Scenario, step: int) -> Scene:
    """The scene the planner saw at ``step`` of ``record`` (``scenario`` regenerated from its seed, type and map
    style).

    Raises:
        ValueError: ``scenario`` is not the recorded one (another token, or its log differs from the record: a
            record of another generator version).
    """
    if scenario.token != record.token or scenario.scenario_type != record.scenario_type:
        raise ValueError(
            f"replay_scene: the record is of {record.token} ({record.scenario_type}), "
            f"got scenario {scenario.token} ({scenario.scenario_type})"
        )
    start = scenario.start_index
    lights = scenario.light_status[start : start + record.light_status.shape[0]]
    same_lights = lights.shape == record.light_status.shape and np.array_equal(lights, record.light_status)
    if not (np.allclose(scenario.ego[start], record.ego[0]) and same_lights):
        raise ValueError(
            f"replay_scene: the regenerated scenario {record.token} differs from the record (made by another "
            "version of the scenario generator); simulate again with --record"
        )
    return scene_at(record.simulation_result(), scenario, step)
