""":class:`FlowDriveCore`: one planning step, Scene -> :class:`~flowdrive_planner.planning.plan.Plan`, as a recipe.

The numbered steps (``docs/planning.md``), each an injected component with a default:

1. features: ``feature_builder(scene)`` -> raw :class:`FlowDriveFeatures` (the one feature path);
2. encode once: ``net.encode(features)`` -> :class:`SceneContext`;
3. sample: ``sampler(net, context, generator)`` -> ``[1, K, T, 4]`` normalized candidates in one batch
   (FlowDrive: K = 1, no guidance; FlowDrive*: K = 30 moderated-guidance candidates), decoded to ego-frame poses;
4. post-process: ``postprocessor(poses, ego_velocity, speed_limit)`` (smoothing, acceleration bounds, the speed
   limit of the lane under ego, or ``default_speed_limit_mps`` where it has none);
5. score: ``scorer(scene, poses, centerline, collided)`` (forecasts, LQR + bicycle re-simulation, PDM-style
   metrics); FlowDrive mode skips it unless ``score_single_candidate``;
6. select the best candidate (first maximum; below ``route_priority.below_speed_mps`` a route-following candidate
   within ``route_priority.margin`` of it, ``planning/route_priority.py``), apply the emergency brake, convert to
   the global frame.

With ``keep_previous_plan`` the plan returned at the previous step, re-timed to now, joins the scored candidates
as candidate 0 (``planning/previous_plan.py``): a new sample replaces it only by scoring strictly better.

With ``network_interval_steps`` N > 1, steps 1-3 run at every N-th step only: in between, the samples of the last
network step, re-timed to now and re-anchored at ego (``planning/sample_reuse.py``), stand in for new ones.
Everything after them (post-processing, rule-based candidates, scoring, selection, the emergency brake) runs every
step on the current scene. On such a step the ``sample`` stage time is the re-timing.

With ``route_copies``, ``idm_candidates`` or ``brake_candidate`` on, rule-based candidates (route-following copies of
samples, PDM-Closed's IDM proposals, the brake plan) are scored after the sampled ones
(``planning/rule_candidates.py``).

With ``budget.step_budget_s`` set, a :class:`~flowdrive_planner.planning.budget.BudgetGuard` is fed each step's
total time and a step over its share of the budget makes the next steps sample fewer candidates or Euler steps
(``planning/budget.py``); off by default.

Any exception or non-finite value, an empty map or a missing route (unless allowed) gives a brake plan along the
route centreline / current lane instead, with ONE logged warning; :meth:`FlowDriveCore.plan` never raises for a
valid :class:`Scene`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, FrozenSet, Literal, Optional, Protocol, Tuple, Union

import numpy as np
import torch

from flowdrive_planner.features import FlowDriveFeatures, build_features
from flowdrive_planner.features.normalize import StateNormalizer
from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.model.loading import load_network
from flowdrive_planner.planning.budget import BudgetGuard, degraded_sampling
from flowdrive_planner.planning.candidates import FlowSampler, decode_candidates
from flowdrive_planner.planning.core_config import CoreConfig
from flowdrive_planner.planning.fallback import brake_plan
from flowdrive_planner.planning.lanes import brake_path, current_lane, speed_limit_at_ego
from flowdrive_planner.planning.plan import Plan
from flowdrive_planner.planning.postprocess import Postprocessor
from flowdrive_planner.planning.previous_plan import DrivenPlan, retimed_candidate
from flowdrive_planner.planning.route_priority import prioritized_index
from flowdrive_planner.planning.rule_candidates import RuleCandidates, with_rule_candidates
from flowdrive_planner.planning.sample_reuse import SampleReuse
from flowdrive_planner.planning.score import CandidateScorer, PdmCandidateScorer, ScoringOutcome
from flowdrive_planner.planning.stage_timer import StageTimer
from flowdrive_planner.scene import Lane, Scene
from flowdrive_planner.scoring import RouteCenterline, needs_emergency_brake, route_centerline

__all__ = ["CoreConfig", "FlowDriveCore", "FlowNetwork"]

LOG = logging.getLogger(__name__)

FeatureBuilder = Callable[[Scene], FlowDriveFeatures]
Sampler = Callable[[Any, Any, Optional[torch.Generator]], torch.Tensor]
PostprocessFn = Callable[[torch.Tensor, torch.Tensor, Optional[float]], torch.Tensor]


class FlowNetwork(Protocol):
    """What the core needs from the network (a :class:`FlowDriveNet`, or a stub in tests)."""

    state_normalizer: StateNormalizer

    def encode(self, features: FlowDriveFeatures) -> Any:
        """Raw features -> an encoded context (``SceneContext``)."""
        ...

    def velocity(self, x_t: torch.Tensor, t: torch.Tensor, context: Any) -> torch.Tensor:
        """Flow velocity ``[N, T, 4]``."""
        ...


class _PlanningError(Exception):
    """A planning step produced something unusable (the message is the fallback reason)."""


@dataclass
class _Progress:
    """What the step has computed so far (kept for the fallback plan)."""

    route: Optional[RouteCenterline] = None
    lane: Optional[Lane] = None
    map_known: bool = False
    candidates: Optional[np.ndarray] = None
    sources: Tuple[str, ...] = ()  # one label per candidate (Plan.candidate_sources)
    outcome: Optional[ScoringOutcome] = None
    timings_ms: Dict[str, float] = field(default_factory=dict)
    budget_level: int = 0


def _network_device(net: Any) -> torch.device:
    parameters = getattr(net, "parameters", None)
    if callable(parameters):
        for parameter in parameters():
            return parameter.device
    return torch.device("cpu")


class FlowDriveCore:
    """The devkit-free FlowDrive / FlowDrive* planning step (see the module docstring for the recipe).

    Args:
        net: the network (a :class:`FlowDriveNet` is put in eval mode).
        config: settings; also configures the default components.
        feature_builder: step 1 (default :func:`build_features`).
        sampler: step 3 (default :class:`FlowSampler` for ``config.mode`` and ``config.sampling``).
        postprocessor: step 4 (default :class:`Postprocessor` with ``config.postprocess``).
        scorer: step 5 (default :class:`PdmCandidateScorer` with ``config.scorer/forecast/tracker``).
        device: where the network runs (default: the device of its parameters).

    The core keeps the obstacles ego has overlapped across calls (PDM ignores them from then on), the time of the
    run's first step (:attr:`run_start_s`, for ``scorer.driven_comfort``) and the budget guard's level
    (:attr:`budget`); call :meth:`reset` before a new scenario.

    Raises:
        ValueError: ``config.budget`` is on with a sampler that is not a :class:`FlowSampler` (the guard degrades
            the sampling settings of a :class:`FlowSampler`).
    """

    def __init__(
        self,
        net: FlowNetwork,
        config: Optional[CoreConfig] = None,
        feature_builder: FeatureBuilder = build_features,
        sampler: Optional[Sampler] = None,
        postprocessor: Optional[PostprocessFn] = None,
        scorer: Optional[CandidateScorer] = None,
        device: Union[str, torch.device, None] = None,
    ) -> None:
        self.config = config if config is not None else CoreConfig()
        self.net = net
        if isinstance(net, torch.nn.Module):
            net.eval()
        self.feature_builder = feature_builder
        self.sampler: Sampler = sampler if sampler is not None else FlowSampler(self.config.mode, self.config.sampling)
        self.postprocessor: PostprocessFn = (
            postprocessor if postprocessor is not None else Postprocessor(self.config.postprocess)
        )
        self.scorer: CandidateScorer = (
            scorer
            if scorer is not None
            else PdmCandidateScorer(self.config.scorer, self.config.forecast, self.config.tracker)
        )
        self.device = torch.device(device) if device is not None else _network_device(net)
        self.collided: FrozenSet[str] = frozenset()
        self.previous: Optional[DrivenPlan] = None  # the last returned plan (kept with keep_previous_plan)
        self.reuse = SampleReuse(self.config.network_interval_steps, self.times_s)  # network_interval_steps > 1
        self.run_start_s: Optional[float] = None  # [s] scene time of the first step since reset (driven comfort)
        self.budget = BudgetGuard(self.config.budget)
        self.rules = RuleCandidates(
            self.config.route_copies,
            self.config.idm_candidates,
            self.config.forecast,
            self.config.fallback if self.config.brake_candidate else None,
        )
        self._degraded_samplers: Tuple[Sampler, ...] = ()
        if self.config.budget.enabled:
            base = self.sampler
            if not isinstance(base, FlowSampler):
                raise ValueError(
                    f"CoreConfig.budget: the budget guard degrades a FlowSampler's settings, got a sampler of type "
                    f"{type(base).__name__} (pass no sampler or a FlowSampler, or set budget.step_budget_s: null)"
                )
            levels = self.config.budget.levels
            self._degraded_samplers = tuple(FlowSampler(base.mode, degraded_sampling(base.config, lv)) for lv in levels)

    @classmethod
    def from_checkpoint(
        cls,
        path: Union[str, Path],
        config: Optional[CoreConfig] = None,
        checkpoint_format: Literal["flowdrive", "official"] = "flowdrive",
        device: Union[str, torch.device] = "cpu",
        **components: Any,
    ) -> FlowDriveCore:
        """A core around the network of a checkpoint: ours (``load_checkpoint``) or the official ``.pth``
        (``import_official_checkpoint``), through :func:`~flowdrive_planner.model.loading.load_network` (one
        read-only copy per process). ``components`` are passed to the constructor."""
        if checkpoint_format not in ("flowdrive", "official"):
            raise ValueError(f"checkpoint_format: expected 'flowdrive' or 'official', got {checkpoint_format!r}")
        net = load_network(path, checkpoint_format, device)
        return cls(net.to(device), config, device=device, **components)

    def reset(self) -> None:
        """Forget the obstacles collided with so far, the previous plan, the kept samples and the run's start time,
        and go back to budget level 0 (call at the start of a scenario)."""
        self.collided = frozenset()
        self.previous = None
        self.reuse.reset()
        self.run_start_s = None
        self.budget.reset()

    @property
    def times_s(self) -> np.ndarray:
        """``[T+1]`` plan times [s]."""
        return np.arange(self.config.horizon_steps + 1) * self.config.dt_s

    # ----------------------------------------------------------------------------------------------------------------
    def plan(self, scene: Scene, generator: Optional[torch.Generator] = None) -> Plan:
        """One planning step (module docstring). ``generator`` seeds the sampling noise (a CPU generator gives
        the same noise on every device). Never raises for a valid ``scene``: failures give a brake plan. The step's
        total time feeds the budget guard, which sets the sampling level of the next step."""
        if not isinstance(scene, Scene):
            raise ValueError(f"FlowDriveCore.plan: scene: expected a Scene, got {type(scene).__name__}")
        start = time.perf_counter()
        if self.run_start_s is None:
            self.run_start_s = float(scene.ego.time_s[-1])
        progress = _Progress(budget_level=self.budget.level)
        try:
            plan = self._plan(scene, generator, progress)
        except Exception as error:  # never let a planning failure escape: brake instead
            reason = str(error) if isinstance(error, _PlanningError) else f"{type(error).__name__}: {error}"
            plan = self._fallback_plan(scene, reason, progress)
        if self.config.keep_previous_plan:
            self.previous = DrivenPlan(float(scene.ego.time_s[-1]) + plan.times_s, plan.poses)
        total_s = time.perf_counter() - start
        plan.timings_ms["total"] = total_s * 1e3
        self.budget.update(total_s)
        return plan

    def _plan(self, scene: Scene, generator: Optional[torch.Generator], progress: _Progress) -> Plan:
        config = self.config
        timer = StageTimer(progress.timings_ms)
        with timer("route"):
            progress.route = route_centerline(scene)
            progress.lane = current_lane(scene, progress.route)
            progress.map_known = True
            if config.require_map and len(scene.map.lanes_within(scene.ego.pose[:2], config.map_check_radius_m)) == 0:
                raise _PlanningError(f"empty map: no lane within {config.map_check_radius_m:g} m of ego")
            if config.require_route and progress.route is None:
                raise _PlanningError(
                    f"no route: none of the {len(scene.route_roadblock_ids)} route roadblocks has a lane in the map"
                )
        now = float(scene.ego.time_s[-1])
        if (reused := self.reuse.reused(now)) is None:
            local = self._network_samples(scene, now, generator, progress, timer)  # [K, T, 3] ego frame
        else:
            with timer("sample"):
                local = torch.from_numpy(reused)
        with timer("postprocess"):
            candidates = self._postprocessed(local, scene, progress)  # [K, T, 3]
            scored = config.mode == "flowdrive_star" or config.score_single_candidate
            sources: Tuple[str, ...] = ("sampled",) * len(candidates)
            if scored:
                candidates, sources = with_rule_candidates(
                    candidates, scene, progress.route, progress.lane, self.rules, self.times_s, self.collided
                )  # [K + N, T, 3]: the sampled ones first
            if scored and config.keep_previous_plan and self.previous is not None:
                kept = retimed_candidate(self.previous, now, self.times_s[1:], scene.ego.pose)
                candidates = np.concatenate([kept[None], candidates])  # [K + 1, T, 3], the kept plan first
                sources = ("previous", *sources)
            progress.candidates, progress.sources = candidates, sources
        outcome: Optional[ScoringOutcome] = None
        if scored:
            with timer("score"):
                centerline = None if progress.route is None else progress.route.points
                outcome = self.scorer(scene, candidates, centerline, self.collided, self.run_start_s)
                progress.outcome = outcome
                self.collided = outcome.collided
            progress.timings_ms.update({f"score.{name}": value for name, value in outcome.timings_ms.items()})
        with timer("select"):
            return self._select(scene, candidates, outcome, progress)

    def _network_samples(
        self, scene: Scene, now: float, generator: Optional[torch.Generator], progress: _Progress, timer: StageTimer
    ) -> torch.Tensor:
        """Steps 1-3 at scene time ``now`` [s]: features, encode, sample, decode -> ``[K, T, 3]`` ego-frame samples,
        float64 (kept as global poses for the next steps when ``network_interval_steps > 1``)."""
        with timer("features"):
            features = self.feature_builder(scene).to(self.device)
        with torch.inference_mode():
            with timer("encode"):
                context = self.net.encode(features)
            with timer("sample"):
                level = progress.budget_level
                sampler = self.sampler if level == 0 else self._degraded_samplers[level - 1]
                normalized = sampler(self.net, context, generator)
        with timer("postprocess"):
            steps = self.config.horizon_steps
            expected = (1, steps, 4)
            if normalized.dim() != 4 or (normalized.shape[0], *normalized.shape[2:]) != expected:
                raise _PlanningError(
                    f"sampler: expected candidates of shape [1, K, {steps}, 4], got {list(normalized.shape)}"
                )
            local = decode_candidates(normalized[0].to("cpu", torch.float64), self.net.state_normalizer)
            if not bool(torch.isfinite(local).all()):
                raise _PlanningError(
                    f"non-finite candidates from the sampler ({int((~torch.isfinite(local)).sum())} values)"
                )
            self.reuse.keep(now, np.asarray(scene.ego.pose), local.numpy())
        return local

    def _postprocessed(self, local: torch.Tensor, scene: Scene, progress: _Progress) -> np.ndarray:
        """Step 4 on ego-frame samples ``[K, T, 3]``: smoothing and acceleration bounds from ego's current
        velocity, the speed limit of the lane under ego -> ``[K, T, 3]`` float64."""
        speed_limit = speed_limit_at_ego(progress.lane, self.config.default_speed_limit_mps)
        velocity = torch.tensor(np.array(scene.ego.velocity[-1]), dtype=torch.float64)  # scene arrays: read-only
        processed = self.postprocessor(local, velocity, speed_limit)
        candidates = processed.detach().cpu().numpy().astype(np.float64)
        if candidates.shape != tuple(local.shape) or not np.all(np.isfinite(candidates)):
            raise _PlanningError("non-finite or misshapen candidates after post-processing")
        return candidates

    def _select(
        self, scene: Scene, candidates: np.ndarray, outcome: Optional[ScoringOutcome], progress: _Progress
    ) -> Plan:
        ego_pose = np.asarray(scene.ego.pose, dtype=np.float64)
        scores = None if outcome is None else outcome.result.scores
        if scores is not None and (scores.shape != (len(candidates),) or not np.all(np.isfinite(scores))):
            raise _PlanningError(f"scorer: expected {len(candidates)} finite scores, got {np.asarray(scores).tolist()}")
        best = None if outcome is None else int(outcome.result.best_index)
        emergency = outcome is not None and bool(outcome.result.emergency_brake)
        drive = best
        if outcome is not None and best is not None and not emergency and self.config.route_priority.enabled:
            speed = scene.ego.speed
            drive = prioritized_index(self.config.route_priority, outcome.result.scores, progress.sources, best, speed)
            if drive != best:
                collision_s = float(outcome.result.metrics.time_to_at_fault_collision_s[drive])
                emergency = needs_emergency_brake(self.config.scorer, collision_s, speed)
        if emergency:
            LOG.debug("emergency brake: the best candidate collides at fault within the brake horizon")
            path = brake_path(progress.route, progress.lane)
            poses = brake_plan(self.config.fallback, self.times_s, ego_pose, scene.ego.speed, path, emergency=True)
            chosen = None
        else:
            chosen = 0 if drive is None else drive
            poses = np.concatenate([ego_pose[None], local_to_global_poses(candidates[chosen], ego_pose)])
        if not np.all(np.isfinite(poses)):
            raise _PlanningError("non-finite poses of the selected plan")
        result = None if outcome is None else outcome.result
        return Plan(
            poses=poses,
            times_s=self.times_s,
            mode=self.config.mode,
            chosen_index=chosen,
            best_index=best,
            scores=scores,
            metrics=None if result is None else result.metrics,
            candidates=candidates,
            timings_ms=progress.timings_ms,
            emergency_brake=emergency,
            budget_level=progress.budget_level,
            candidate_sources=progress.sources,
        )

    def _fallback_plan(self, scene: Scene, reason: str, progress: _Progress) -> Plan:
        """A brake plan at ``fallback.deceleration_mps2`` along the route / current lane, with one warning."""
        LOG.warning("FlowDrive planning fell back to a brake plan: %s", reason)
        config = self.config
        ego_pose = np.asarray(scene.ego.pose, dtype=np.float64)
        path = None
        try:
            if not progress.map_known:
                progress.route = route_centerline(scene)
                progress.lane = current_lane(scene, progress.route)
            path = brake_path(progress.route, progress.lane)
            poses = brake_plan(config.fallback, self.times_s, ego_pose, scene.ego.speed, path)
        except Exception:  # the map itself is unusable: brake straight ahead
            poses = brake_plan(config.fallback, self.times_s, ego_pose, scene.ego.speed)
        candidates = progress.candidates
        if candidates is None or candidates.shape[1:] != (config.horizon_steps, 3):
            candidates = None
        scores, metrics, best = None, None, None
        if progress.outcome is not None and candidates is not None:
            result = progress.outcome.result
            if result.scores.shape == (len(candidates),) and np.all(np.isfinite(result.scores)):
                scores, metrics, best = result.scores, result.metrics, int(result.best_index)
        return Plan(
            poses=poses,
            times_s=self.times_s,
            mode=config.mode,
            best_index=best,
            scores=scores,
            metrics=metrics,
            candidates=candidates,
            timings_ms=progress.timings_ms,
            fallback=True,
            fallback_reason=reason,
            budget_level=progress.budget_level,
            candidate_sources=progress.sources if candidates is not None else (),
        )
