"""Aggregation of the metrics into one score per candidate, configured by :class:`ScorerConfig`.

``pdm_compat`` reproduces tuplan_garage's PDM scorer::

    score = NC * DAC * DDC * (w_ep EP + w_ttc TTC + w_c C) / (w_ep + w_ttc + w_c)     (5, 5, 2)

``default`` adds the two terms PDM lacks, as weighted terms::

    score = NC * DAC * DDC * (w_ep EP + w_ttc TTC + w_c C + w_sl SL + w_rl RL) / (sum of weights)

with SL the speed-limit compliance (nuPlan's weight 4) and RL the red-light compliance (weight 8: larger than
progress + comfort, so running a red light never wins on progress or comfort alone, while candidates that all run
it stay ranked). EP is normalised by the best candidate of the same call, so scores compare only within a call.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from typing import Any, Dict, Literal, Mapping, Optional, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.scoring import metrics
from flowdrive_planner.scoring.collisions import (
    CollisionResult,
    ObstacleOccupancy,
    at_fault_collisions,
    time_to_collision,
)
from flowdrive_planner.scoring.comfort import ComfortBounds, comfort_checks
from flowdrive_planner.scoring.context import ScoringContext
from flowdrive_planner.scoring.driven_comfort import DrivenHistory, driven_comfort
from flowdrive_planner.scoring.metrics import EgoArea
from flowdrive_planner.scoring.states import ego_box_coords, grown_vehicle, speeds
from flowdrive_planner.state_index import NUM_STATE_CHANNELS
from flowdrive_planner.validation import check_array, check_fields, check_non_negative, check_numbers

__all__ = [
    "SCORER_MODES",
    "MetricBreakdown",
    "ScoreResult",
    "ScorerConfig",
    "ScorerMode",
    "needs_emergency_brake",
    "score_candidates",
]

ScorerMode = Literal["pdm_compat", "default"]
SCORER_MODES: Tuple[str, ...] = typing.get_args(ScorerMode)


@dataclass(frozen=True)
class ScorerConfig:
    """Scorer settings (one YAML node; units in the comments)."""

    mode: ScorerMode = "default"  # "pdm_compat" | "default"
    progress_weight: float = 5.0
    ttc_weight: float = 5.0
    comfort_weight: float = 2.0
    speed_limit_weight: float = 4.0  # default mode only
    red_light_weight: float = 8.0  # default mode only
    min_progress_m: float = 0.1  # [m] below this best progress, EP = 1 for every admissible candidate
    direction_compliance_m: float = 2.0  # [m] off-route stretch still fully compliant
    direction_violation_m: float = 6.0  # [m] off-route stretch from which DDC = 0
    collision_stopped_speed_mps: float = 0.05  # [m/s] ego at most this fast: a collision is not its fault
    static_collision_score: float = 0.5  # NC after an at-fault hit of a static object
    ttc_offsets_steps: Tuple[int, ...] = (0, 3, 6, 9)  # [steps of dt] TTC projections (0 .. 0.9 s)
    ttc_stopped_speed_mps: float = 5e-3  # [m/s] slower steps are skipped by TTC
    ttc_margin_m: float = 0.0  # [m] TTC tests an ego box grown by this much on every side (PDM: 0)
    max_overspeed_mps: float = 2.23  # [m/s] mean overspeed at which SL reaches 0
    emergency_brake_time_s: float = 2.0  # [s] brake when the best candidate collides this soon ...
    emergency_brake_max_speed_mps: float = 5.0  # [m/s] ... and ego is at most this fast
    comfort: ComfortBounds = field(default_factory=ComfortBounds)
    driven_comfort: bool = False  # C also needs the closed-loop metric's bounds on the drive so far + the candidate
    rank_failed: bool = False  # every score 0: choose the candidate that stays on-road and collision-free longest

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_non_negative, [f"{name}_weight" for name in self.weights()] + ["ttc_margin_m"])
        if sum(self.weights().values()) <= 0:
            raise ValueError("ScorerConfig: expected the weighted-metric weights to sum to > 0, got 0")
        if not self.direction_compliance_m <= self.direction_violation_m:
            raise ValueError(
                "ScorerConfig.direction_compliance_m: expected <= direction_violation_m, got "
                f"{self.direction_compliance_m} > {self.direction_violation_m}"
            )
        offsets = self.ttc_offsets_steps
        check_numbers(
            "ScorerConfig.ttc_offsets_steps", offsets, min_length=1, integer=True, non_decreasing=True, at_least=0
        )

    def weights(self) -> Dict[str, float]:
        """The weights of the weighted metrics the mode uses, by metric name."""
        weights = {"progress": self.progress_weight, "ttc": self.ttc_weight, "comfort": self.comfort_weight}
        if self.mode == "default":
            weights.update(speed_limit=self.speed_limit_weight, red_light=self.red_light_weight)
        return weights

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> ScorerConfig:
        """Build from a plain mapping (e.g. an OmegaConf node converted to a container); unknown keys fail."""
        return from_mapping(cls, values)

    def to_dict(self) -> Dict[str, Any]:
        """Plain mapping (YAML-ready) that :meth:`from_dict` turns back into this config."""
        return to_mapping(self)


@dataclass(frozen=True, eq=False)
class MetricBreakdown:
    """Per-candidate metrics ``[K]`` (unless noted) behind the scores.

    Attributes:
        no_at_fault_collision: NC in {0, 0.5, 1}.
        drivable_area_compliance: DAC in {0, 1}.
        driving_direction_compliance: DDC in {0, 0.5, 1}.
        multiplicative: NC * DAC * DDC.
        progress_raw: progress along the centreline [m].
        ego_progress: EP, normalised progress in [0, 1].
        time_to_collision: TTC in {0, 1}.
        comfortable: C in {0, 1}; ``comfort_checks`` ``[K, 6]`` the individual checks.
        speed_limit_compliance: SL in [0, 1] (weighted in the default mode only).
        red_light_compliance: RL in {0, 1} (weighted in the default mode only).
        time_to_at_fault_collision_s, time_to_ttc_infraction_s: [s], ``inf`` if none.
        ego_areas: ``[K, T+1, 3]`` flags (:class:`~flowdrive_planner.scoring.metrics.EgoArea`).
        driven_comfortable: ``[K]`` the closed-loop comfort of the drive so far joined to each candidate
            (:mod:`~flowdrive_planner.scoring.driven_comfort`), folded into ``comfortable``; None when not checked.
    """

    no_at_fault_collision: np.ndarray
    drivable_area_compliance: np.ndarray
    driving_direction_compliance: np.ndarray
    multiplicative: np.ndarray
    progress_raw: np.ndarray
    ego_progress: np.ndarray
    time_to_collision: np.ndarray
    comfortable: np.ndarray
    comfort_checks: np.ndarray
    speed_limit_compliance: np.ndarray
    red_light_compliance: np.ndarray
    time_to_at_fault_collision_s: np.ndarray
    time_to_ttc_infraction_s: np.ndarray
    ego_areas: np.ndarray
    driven_comfortable: Optional[np.ndarray] = None


@dataclass(frozen=True, eq=False)
class ScoreResult:
    """Scores ``[K]`` in [0, 1], their breakdown, the best index (first on ties) and the emergency-brake flag.

    ``emergency_brake`` is True when the best candidate has an at-fault collision within
    ``emergency_brake_time_s`` while ego is at most ``emergency_brake_max_speed_mps`` fast.
    ``collisions`` lists the first contact of every (candidate, obstacle) pair.
    """

    scores: np.ndarray
    metrics: MetricBreakdown
    best_index: int
    emergency_brake: bool
    collisions: CollisionResult


def _longest_admissible(flags: np.ndarray, collision_step: np.ndarray) -> int:
    """The candidate whose first drivable-area exit or at-fault collision comes last (the first one on ties):
    ``flags`` ``[K, T+1, 3]`` ego areas, ``collision_step`` ``[K]`` (``inf`` if none)."""
    off_road = flags[..., EgoArea.NON_DRIVABLE_AREA]
    steps = off_road.shape[1]
    first_exit = np.where(off_road.any(axis=1), np.argmax(off_road, axis=1), steps).astype(np.float64)
    return int(np.argmax(np.minimum(first_exit, collision_step)))


def needs_emergency_brake(config: ScorerConfig, time_to_collision_s: float, ego_speed_mps: float) -> bool:
    """Whether the emergency brake replaces a candidate whose first at-fault collision is ``time_to_collision_s``
    [s] away (``inf``: none) while ego drives ``ego_speed_mps`` [m/s]."""
    return bool(
        time_to_collision_s <= config.emergency_brake_time_s and ego_speed_mps <= config.emergency_brake_max_speed_mps
    )


def score_candidates(
    states: np.ndarray,
    context: ScoringContext,
    config: ScorerConfig = ScorerConfig(),
    driven: Optional[DrivenHistory] = None,
) -> ScoreResult:
    """Score simulated candidates ``states`` ``[K, T+1, 11]`` (row 0 = now, step ``context.dt``).

    With ``config.driven_comfort`` and a ``driven`` history, a candidate is comfortable only if joining it to the
    drive so far also keeps the closed-loop comfort metric in its bounds.

    Raises:
        ValueError: on a bad shape, non-finite states, or a forecast shorter than ``T + 1 + max TTC offset``.
    """
    states = check_array("states", states, (None, None, NUM_STATE_CHANNELS))
    num_candidates, num_steps = states.shape[:2]
    if num_candidates < 1 or num_steps < 2:
        raise ValueError(f"states: expected shape [K >= 1, T+1 >= 2, 11], got {list(states.shape)}")
    needed = num_steps + max(config.ttc_offsets_steps)
    if context.obstacles.num_steps < needed:
        raise ValueError(
            f"ScoringContext.obstacles: expected >= {needed} forecast steps for {num_steps} states, "
            f"got {context.obstacles.num_steps}"
        )
    coords = ego_box_coords(states, context.vehicle)
    areas = metrics.ego_areas(coords, context.drivable_area)
    flags = areas.flags
    several_lanes_or_off_road = flags[..., EgoArea.MULTIPLE_LANES] | flags[..., EgoArea.NON_DRIVABLE_AREA]

    occupancy = ObstacleOccupancy(context.obstacles, context.collided_tokens)
    collisions = at_fault_collisions(
        states,
        coords,
        several_lanes_or_off_road,
        occupancy,
        config.collision_stopped_speed_mps,
        config.static_collision_score,
    )
    ddc = metrics.driving_direction_compliance(
        coords, flags, config.direction_compliance_m, config.direction_violation_m
    )
    dac = metrics.drivable_area_compliance(flags)
    progress_raw = metrics.progress_along(coords, context.centerline_string)
    exposed = several_lanes_or_off_road | metrics.rear_axle_in_polygons(states, context.intersections)
    ttc_coords = coords
    if config.ttc_margin_m > 0:
        ttc_coords = ego_box_coords(states, grown_vehicle(context.vehicle, config.ttc_margin_m))
    ttc = time_to_collision(
        states,
        ttc_coords,
        exposed,
        occupancy,
        context.dt,
        config.ttc_offsets_steps,
        config.ttc_stopped_speed_mps,
    )
    checks = comfort_checks(states, context.dt, config.comfort)
    comfortable = np.asarray(checks.all(axis=-1), dtype=np.float64)
    driven_ok = None
    if config.driven_comfort and driven is not None:
        rear_axle_to_center = context.vehicle.rear_axle_to_center
        driven_ok = driven_comfort(
            driven.states, states, context.dt, rear_axle_to_center, driven.starts_run, config.comfort
        )
        comfortable = comfortable * driven_ok
    speed_limit = metrics.speed_limit_compliance(states, areas.center_limit_mps, config.max_overspeed_mps)
    red_light = metrics.red_light_compliance(coords, context.red_lights)

    multiplicative = collisions.score * ddc * dac
    ego_progress = metrics.normalized_progress(progress_raw, multiplicative, config.min_progress_m)
    values = {
        "progress": ego_progress,
        "ttc": ttc.score,
        "comfort": comfortable,
        "speed_limit": speed_limit,
        "red_light": red_light,
    }
    weights = config.weights()
    weighted = sum(weight * values[name] for name, weight in weights.items())
    scores = multiplicative * (np.asarray(weighted) / sum(weights.values()))

    best_index = int(np.argmax(scores))
    if config.rank_failed and not np.any(scores > 0):
        best_index = _longest_admissible(flags, collisions.first_step)
    time_to_collision_s = collisions.first_step * context.dt
    ego_speed = float(speeds(context.ego_state))
    emergency_brake = needs_emergency_brake(config, float(time_to_collision_s[best_index]), ego_speed)
    breakdown = MetricBreakdown(
        no_at_fault_collision=collisions.score,
        drivable_area_compliance=dac,
        driving_direction_compliance=ddc,
        multiplicative=multiplicative,
        progress_raw=progress_raw,
        ego_progress=ego_progress,
        time_to_collision=ttc.score,
        comfortable=comfortable,
        comfort_checks=checks,
        speed_limit_compliance=speed_limit,
        red_light_compliance=red_light,
        time_to_at_fault_collision_s=time_to_collision_s,
        time_to_ttc_infraction_s=ttc.first_step * context.dt,
        ego_areas=flags,
        driven_comfortable=driven_ok,
    )
    return ScoreResult(scores, breakdown, best_index, emergency_brake, collisions)
