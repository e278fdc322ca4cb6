""":class:`FlowDrivePlanner`: the FlowDrive / FlowDrive* planning core as a nuPlan ``AbstractPlanner``.

A thin adapter: each step converts the devkit input into a :class:`~flowdrive_planner.scene.Scene`
(:class:`~flowdrive_planner.nuplan.simulation.convert.SceneConverter`), runs
:class:`~flowdrive_planner.planning.FlowDriveCore` and returns its plan as an ``InterpolatedTrajectory`` of devkit
``EgoState`` objects that starts with the current state (41 states for the 4 s plan, 81 when extended to 8 s at
constant velocity).

- The constructor stores paths and plain settings only (the devkit builds one planner per scenario and ships it to
  the workers with pickle); the network is loaded in :meth:`FlowDrivePlanner.initialize` and cached per process.
- ``requires_scenario = False``: the planner sees only what a submission sees.
- :meth:`FlowDrivePlanner.compute_planner_trajectory` does not raise while a finite ego state exists: a failure
  gives one warning and a brake plan from the last finite ego state (a stationary plan there when the brake plan
  cannot be built); with no finite ego state at all it raises a ``ValueError`` (nothing to brake from).
- :meth:`FlowDrivePlanner.generate_planner_report` adds per-step conversion and planning times, fallback flags and
  the core's stage times (``encode_runtimes``, ``sample_runtimes``, ``score_runtimes``, ...).
"""

from __future__ import annotations

import functools
import logging
import math
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Type

import numpy as np
import torch
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.planning.simulation.observation.observation_type import DetectionsTracks, Observation
from nuplan.planning.simulation.planner.abstract_planner import (
    AbstractPlanner,
    PlannerInitialization,
    PlannerInput,
)
from nuplan.planning.simulation.planner.planner_report import PlannerReport
from nuplan.planning.simulation.trajectory.abstract_trajectory import AbstractTrajectory
from nuplan.planning.simulation.trajectory.interpolated_trajectory import InterpolatedTrajectory

from flowdrive_planner.cpu_runtime import DEFAULT_THREADS, configure_process
from flowdrive_planner.features import FeatureConfig, build_features
from flowdrive_planner.model import FlowDriveNet
from flowdrive_planner.model.loading import load_network
from flowdrive_planner.nuplan.simulation.convert import ConversionConfig, SceneConverter
from flowdrive_planner.nuplan.simulation.ego_fallback import (
    is_finite_ego_state,
    newest_finite_ego_state,
    retimed_ego_state,
    stationary_ego_states,
)
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import read_lightning_checkpoint
from flowdrive_planner.nuplan.simulation.planner_report import STAGE_REPORT_FIELDS, FlowDrivePlannerReport
from flowdrive_planner.nuplan.simulation.trajectory import extend_constant_velocity, plan_to_ego_states
from flowdrive_planner.planning import PLANNER_MODES, CoreConfig, FlowDriveCore
from flowdrive_planner.planning.fallback import brake_plan
from flowdrive_planner.planning.seeding import step_generator
from flowdrive_planner.planning.stages import CORE_STAGES

__all__ = ["STAGE_REPORT_FIELDS", "FlowDrivePlanner", "FlowDrivePlannerReport", "load_planner_network"]

LOG = logging.getLogger(__name__)

CHECKPOINT_FORMATS = ("flowdrive", "official", "lightning")


def load_planner_network(
    checkpoint_path: Optional[str], checkpoint_format: str, device: torch.device, random_weights_seed: Optional[int]
) -> FlowDriveNet:
    """The planner's network on ``device`` in eval mode, through the one loader of every planner
    (:func:`~flowdrive_planner.model.loading.load_network`: cached per process, read-only use) with the devkit's own
    ``lightning`` format added.

    With ``checkpoint_path`` None: the network shipped in the package (:mod:`flowdrive_planner.weights`, trained on
    the embedded world only), or with ``random_weights_seed`` set, a default-size network with random weights drawn
    from that seed (smoke tests).

    Raises:
        ValueError: no checkpoint path with a format other than ``flowdrive``.
        FileNotFoundError: the path does not name a file (the message names it).
        CheckpointError: the file is not a checkpoint of ``checkpoint_format``.
    """
    if checkpoint_path is None and random_weights_seed is None and checkpoint_format != "flowdrive":
        raise ValueError(
            f"FlowDrivePlanner: checkpoint_path is null but checkpoint_format is "
            f"{checkpoint_format!r}; give the checkpoint's path"
        )
    try:
        return load_network(
            checkpoint_path,
            checkpoint_format,
            device,
            readers={"lightning": _read_lightning},  # run_training model=flow_drive_model (EMA weights when stored)
            random_weights_seed=random_weights_seed,
        )
    except FileNotFoundError as error:
        raise FileNotFoundError(f"FlowDrivePlanner: {error}") from error


def _read_lightning(path: Path, device: torch.device) -> FlowDriveNet:
    return read_lightning_checkpoint(path, map_location=device)


def _resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    resolved = torch.device(device)
    if resolved.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"FlowDrivePlanner: device {device!r} requested but CUDA is not available")
    return resolved


class FlowDrivePlanner(AbstractPlanner):
    """FlowDrive (``mode: flowdrive``, one sample) or FlowDrive* (``mode: flowdrive_star``, guided candidates scored
    PDM-style) for nuPlan simulation and submission.

    Args:
        checkpoint_path: a FlowDrive checkpoint (``checkpoint_format: flowdrive``, ``save_checkpoint``), an
            official ``.pth`` (``official``) or a ``run_training`` ``.ckpt`` of ``model=flow_drive_model``
            (``lightning``); ``~`` and environment variables are expanded. Checked in :meth:`initialize`.
        checkpoint_format: ``flowdrive``, ``official`` or ``lightning``.
        mode: ``flowdrive`` or ``flowdrive_star`` (overrides ``core.mode``).
        device: ``cpu``, ``cuda``, ``cuda:N`` or ``auto``.
        num_threads: torch CPU threads for this process (None: leave torch's setting); :meth:`initialize` also
            tunes glibc's allocator (:func:`~flowdrive_planner.cpu_runtime.configure_process`).
        output_horizon_s: length [s] of the returned trajectory; beyond the core's plan (4 s) it is extended at
            constant velocity (8 s for the leaderboard's open-loop metrics; 4 s reproduces the official planner).
        seed: noise seed; step ``i`` samples with :func:`~flowdrive_planner.planning.seeding.step_seed` ``(seed, i)``.
        core: the planner-step settings (a ``CoreConfig`` mapping, ``config/core/default.yaml``); None: defaults.
        conversion: devkit -> Scene settings (a ``ConversionConfig`` mapping); None: defaults.
        features: feature-path settings (a ``FeatureConfig`` mapping); None: defaults (the released layout).
        random_weights: with ``checkpoint_path`` null, run an untrained default-size network (smoke tests only).
        planner_name: the name nuPlan files results under (None: ``flow_drive`` / ``flow_drive_star`` by mode).
    """

    requires_scenario: bool = False

    def __init__(
        self,
        checkpoint_path: Optional[str] = None,
        checkpoint_format: str = "flowdrive",
        mode: str = "flowdrive_star",
        device: str = "cpu",
        num_threads: Optional[int] = DEFAULT_THREADS,
        output_horizon_s: float = 8.0,
        seed: int = 0,
        core: Optional[Mapping[str, Any]] = None,
        conversion: Optional[Mapping[str, Any]] = None,
        features: Optional[Mapping[str, Any]] = None,
        random_weights: bool = False,
        planner_name: Optional[str] = None,
    ) -> None:
        if mode not in PLANNER_MODES:
            raise ValueError(f"FlowDrivePlanner.mode: expected one of {PLANNER_MODES}, got {mode!r}")
        if checkpoint_format not in CHECKPOINT_FORMATS:
            raise ValueError(
                f"FlowDrivePlanner.checkpoint_format: expected one of {CHECKPOINT_FORMATS}, got {checkpoint_format!r}"
            )
        if num_threads is not None and (isinstance(num_threads, bool) or int(num_threads) < 1):
            raise ValueError(f"FlowDrivePlanner.num_threads: expected null or an integer >= 1, got {num_threads!r}")
        core_values = dict(core or {})
        core_values["mode"] = mode
        self._core_config = CoreConfig.from_dict(core_values)
        plan_horizon_s = self._core_config.horizon_steps * self._core_config.dt_s
        if not (isinstance(output_horizon_s, (int, float)) and math.isfinite(output_horizon_s)) or (
            output_horizon_s < plan_horizon_s - 1e-9
        ):
            raise ValueError(
                f"FlowDrivePlanner.output_horizon_s: expected a number >= the plan horizon "
                f"{plan_horizon_s:g} s, got {output_horizon_s!r}"
            )
        self._conversion_config = ConversionConfig.from_dict(conversion)
        self._feature_config = FeatureConfig(**dict(features or {}))
        self._checkpoint_path = None if checkpoint_path is None else str(checkpoint_path)
        self._checkpoint_format = checkpoint_format
        self._mode = mode
        self._device = str(device)
        self._num_threads = None if num_threads is None else int(num_threads)
        self._output_steps = int(np.rint(float(output_horizon_s) / self._core_config.dt_s))
        self._seed = int(seed)
        self._random_weights = bool(random_weights)
        self._planner_name = planner_name or ("flow_drive_star" if mode == "flowdrive_star" else "flow_drive")
        self._reset_runtime()

    def _reset_runtime(self) -> None:
        """Runtime state (never pickled): the core, the converter, the initialization and the step statistics."""
        self._core: Optional[FlowDriveCore] = None
        self._converter: Optional[SceneConverter] = None
        self._initialization: Optional[PlannerInitialization] = None
        self._conversion_runtimes: List[float] = []
        self._planning_runtimes: List[float] = []
        self._fallback_flags: List[float] = []
        self._stage_runtimes: Dict[str, List[float]] = {stage: [] for stage in CORE_STAGES}
        self._last_finite_ego: Optional[DevkitEgoState] = None

    def __getstate__(self) -> Dict[str, Any]:
        """Only the settings travel (call :meth:`initialize` after unpickling)."""
        state = dict(self.__dict__)
        for name in ("_core", "_converter", "_initialization", "_last_finite_ego"):
            state[name] = None
        state["_conversion_runtimes"], state["_planning_runtimes"], state["_fallback_flags"] = [], [], []
        state["_stage_runtimes"] = {stage: [] for stage in CORE_STAGES}
        return state

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.__dict__.update(state)

    # ----------------------------------------------------------------------------------------------------------------
    def name(self) -> str:
        """Inherited: the name results are filed under."""
        return self._planner_name

    def observation_type(self) -> Type[Observation]:
        """Inherited: tracked boxes."""
        return DetectionsTracks

    @property
    def mode(self) -> str:
        """``flowdrive`` or ``flowdrive_star``."""
        return self._mode

    @property
    def core(self) -> Optional[FlowDriveCore]:
        """The planning core (None before :meth:`initialize`)."""
        return self._core

    def initialize(self, initialization: PlannerInitialization) -> None:
        """Load (or reuse) the network, build the core and the scene converter for a new scenario.

        Raises:
            FileNotFoundError: ``checkpoint_path`` does not name a file (the message names the path).
            ValueError: ``checkpoint_path`` is null without ``random_weights``.
            RuntimeError: a CUDA device was asked for but CUDA is not available.
        """
        configure_process(self._num_threads)
        device = _resolve_device(self._device)
        seed = self._seed if self._random_weights else None
        net = load_planner_network(self._checkpoint_path, self._checkpoint_format, device, seed)
        feature_builder = functools.partial(build_features, config=self._feature_config)
        self._core = FlowDriveCore(net, self._core_config, feature_builder=feature_builder, device=device)
        self._core.reset()
        self._converter = SceneConverter(self._conversion_config)
        self._initialization = initialization
        self._last_finite_ego = None
        self._conversion_runtimes, self._planning_runtimes, self._fallback_flags = [], [], []
        self._stage_runtimes = {stage: [] for stage in CORE_STAGES}

    def compute_planner_trajectory(self, current_input: PlannerInput) -> AbstractTrajectory:
        """Inherited: one planning step.

        Any failure (an uninitialized planner, a malformed or non-finite history, a conversion or core error, a
        plan that cannot become devkit states) gives one warning and a brake plan from the last finite ego state
        (:meth:`_fallback_trajectory`); when even the brake plan cannot be built, a stationary plan at that pose.

        Raises:
            ValueError: the step failed and no finite ego state exists to brake from: none in this input's
                history and none in the earlier steps since :meth:`initialize` (there is no pose to plan from).
        """
        start = time.perf_counter()
        converted = start
        fallback = True
        stage_ms: Mapping[str, float] = {}
        last_finite = self._remember_finite_state(current_input)
        try:
            if self._core is None or self._converter is None or self._initialization is None:
                raise RuntimeError("initialize() was not called")
            try:  # reading and converting the input: conversion time, failed or not
                ego_state = current_input.history.current_state[0]
                if not is_finite_ego_state(ego_state):
                    raise ValueError(
                        "the current ego state has a non-finite or missing value (rear-axle pose, velocity, "
                        "acceleration, steering angle, yaw rate or wheel base)"
                    )
                scene = self._converter.from_planner_input(current_input, self._initialization)
            finally:
                converted = time.perf_counter()
            generator = step_generator(self._seed, int(current_input.iteration.index))
            plan = self._core.plan(scene, generator)
            stage_ms = plan.timings_ms
            poses, times_s, fallback = plan.poses, plan.times_s, plan.fallback
            trajectory = self._trajectory(poses, times_s, ego_state)
        except Exception as error:  # never let a failure escape into the simulation: brake instead
            trajectory = self._fallback_trajectory(current_input, last_finite, error)
            fallback = True
        end = time.perf_counter()
        self._conversion_runtimes.append(converted - start)
        self._planning_runtimes.append(end - converted)
        self._fallback_flags.append(1.0 if fallback else 0.0)
        for stage, runtimes in self._stage_runtimes.items():
            runtimes.append(stage_ms.get(stage, 0.0) / 1e3)
        return trajectory

    def _remember_finite_state(self, current_input: Any) -> Optional[DevkitEgoState]:
        """The newest finite ego state seen in this scenario: this input's history or an earlier step's, whichever
        is later (kept for the steps whose history has none). Never raises."""
        newest = newest_finite_ego_state(getattr(current_input, "history", None))
        remembered = self._last_finite_ego
        if newest is not None and (remembered is None or newest.time_us >= remembered.time_us):
            self._last_finite_ego = newest
        return self._last_finite_ego

    def _trajectory(self, poses: np.ndarray, times_s: np.ndarray, ego_state: Any) -> InterpolatedTrajectory:
        poses, times_s = extend_constant_velocity(poses, times_s, self._output_steps)
        return InterpolatedTrajectory(plan_to_ego_states(poses, times_s, ego_state))

    def _fallback_trajectory(
        self, current_input: Any, last_finite: Optional[DevkitEgoState], error: Exception
    ) -> InterpolatedTrajectory:
        """The plan of a failed step, with its one warning: braking straight ahead from ``last_finite`` (re-stamped
        to the iteration's time when it is older), or standing at its pose when the brake plan fails too.

        Raises:
            ValueError: ``last_finite`` is None (nothing finite to brake from; chained to ``error``).
        """
        index = getattr(getattr(current_input, "iteration", None), "index", "?")
        failure = f"{type(error).__name__}: {error}"
        if last_finite is None:
            raise ValueError(
                f"FlowDrivePlanner step {index} failed ({failure}) and no finite ego state exists to brake from "
                "(none in the history, none in the earlier steps of this scenario)"
            ) from error
        anchor = self._stamped_now(last_finite, current_input)
        try:
            trajectory = self._brake_trajectory(anchor)
            outcome = "a brake plan"
        except Exception as brake_error:  # the last resort: stand still at the last finite pose
            times_s = np.arange(self._output_steps + 1) * self._core_config.dt_s
            trajectory = InterpolatedTrajectory(stationary_ego_states(anchor, times_s))
            outcome = f"a stationary plan (the brake plan failed too: {type(brake_error).__name__}: {brake_error})"
        pose = anchor.rear_axle
        LOG.warning(
            "FlowDrivePlanner step %s failed (%s); returning %s from the ego state at (%.2f, %.2f, %.3f)%s",
            index,
            failure,
            outcome,
            pose.x,
            pose.y,
            pose.heading,
            "" if anchor is last_finite else f" of {last_finite.time_us} us, re-stamped to {anchor.time_us} us",
        )
        return trajectory

    @staticmethod
    def _stamped_now(state: DevkitEgoState, current_input: Any) -> DevkitEgoState:
        """``state`` at the iteration's time when that is readable and later (a plan must start now), else itself."""
        try:
            now_us = current_input.iteration.time_us
            if isinstance(now_us, (int, np.integer)) and not isinstance(now_us, bool) and now_us > state.time_us:
                return retimed_ego_state(state, int(now_us))
        except Exception:  # a malformed iteration: keep the state's own time
            pass
        return state

    def _brake_trajectory(self, ego_state: DevkitEgoState) -> InterpolatedTrajectory:
        """Brake straight ahead from a finite ego state (no map needed)."""
        config = self._core_config
        times_s = np.arange(config.horizon_steps + 1) * config.dt_s
        pose = np.array([ego_state.rear_axle.x, ego_state.rear_axle.y, ego_state.rear_axle.heading])
        speed = float(ego_state.dynamic_car_state.rear_axle_velocity_2d.x)
        poses = brake_plan(config.fallback, times_s, pose, speed)
        return self._trajectory(poses, times_s, ego_state)

    def generate_planner_report(self, clear_stats: bool = True) -> PlannerReport:
        """Inherited: the devkit runtimes plus conversion / planning times, fallback flags and the core's stage
        times per step."""
        report = FlowDrivePlannerReport(
            compute_trajectory_runtimes=list(self._compute_trajectory_runtimes),
            scene_conversion_runtimes=list(self._conversion_runtimes),
            planning_runtimes=list(self._planning_runtimes),
            fallback_flags=list(self._fallback_flags),
            **{STAGE_REPORT_FIELDS[stage]: list(runtimes) for stage, runtimes in self._stage_runtimes.items()},
        )
        if clear_stats:
            self._compute_trajectory_runtimes: List[float] = []
            self._conversion_runtimes, self._planning_runtimes, self._fallback_flags = [], [], []
            self._stage_runtimes = {stage: [] for stage in CORE_STAGES}
        return report
