"""Driven comfort: the closed-loop comfort metric on the drive so far joined to each candidate."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pytest

from flowdrive_planner.scene import EgoState
from flowdrive_planner.scoring import ScorerConfig, driven_history, score_candidates
from flowdrive_planner.scoring.comfort import comfort_checks
from flowdrive_planner.scoring.driven_comfort import closed_loop_comfort, driven_comfort, driven_states
from flowdrive_planner.state_index import StateIndex
from tests.scoring.scenes import context

DT = 0.1
REAR_AXLE_TO_CENTER = 1.461  # [m]


def drive(accelerations: Sequence[float], speed: float = 10.0) -> np.ndarray:
    """States ``[F, 11]`` along +x from x = 0 at ``speed`` [m/s], frame i accelerating at ``accelerations[i]``."""
    ax = np.asarray(accelerations, dtype=np.float64)
    velocity = speed + np.concatenate([[0.0], np.cumsum(ax[:-1]) * DT])
    states = np.zeros((len(ax), 11))
    states[:, StateIndex.X] = np.concatenate([[0.0], np.cumsum(velocity[:-1]) * DT])
    states[:, StateIndex.Y] = -1.75
    states[:, StateIndex.VELOCITY_X] = velocity
    states[:, StateIndex.ACCELERATION_X] = ax
    return states


def step(value: float) -> np.ndarray:
    """A 41-state candidate from a steady state that accelerates at ``value`` [m/s^2] from its first step on."""
    return drive([0.0] + [value] * 40)[None]


def steady(frames: int) -> np.ndarray:
    return drive([0.0] * frames)


def test_steady_and_constant_acceleration_drives_are_comfortable() -> None:
    assert closed_loop_comfort(steady(60), DT, REAR_AXLE_TO_CENTER).all()
    assert closed_loop_comfort(drive([1.0] * 60), DT, REAR_AXLE_TO_CENTER).all()
    assert not closed_loop_comfort(drive([2.6] * 60), DT, REAR_AXLE_TO_CENTER).any()  # above 2.4 m/s^2 everywhere


def test_a_brake_step_at_the_start_of_a_run_is_uncomfortable_only_there() -> None:
    braking = step(-3.5)
    assert comfort_checks(braking, DT).all()  # PDM's own check: comfortable on its own
    # At the run's first frame the metric's one-sided edge fit turns the step into a jerk above 4.13 m/s^3 ...
    assert driven_comfort(braking[0, :1], braking, DT, REAR_AXLE_TO_CENTER, run_start_included=True).tolist() == [False]
    # ... after 3 s of steady driving the centred filter sees the same step as comfortable.
    assert driven_comfort(steady(30), braking, DT, REAR_AXLE_TO_CENTER, run_start_included=False).tolist() == [True]


def test_a_hard_step_mid_run_fails_and_a_ramp_passes() -> None:
    candidates = np.concatenate([step(-4.0), drive([0.0, *np.maximum(-0.2 * np.arange(1, 41), -4.0)])[None]])
    ok = driven_comfort(steady(40), candidates, DT, REAR_AXLE_TO_CENTER, run_start_included=False)
    assert ok.tolist() == [False, True]


def test_a_past_violation_outside_the_window_does_not_count() -> None:
    past = drive([0.0] * 10 + [-6.0] * 3 + [0.0] * 40)  # a hard jolt 4 s ago
    assert not closed_loop_comfort(past, DT, REAR_AXLE_TO_CENTER).all()
    assert driven_comfort(past, step(0.0), DT, REAR_AXLE_TO_CENTER, run_start_included=True).tolist() == [True]


def test_short_history_of_an_older_run_passes_and_bad_shapes_raise() -> None:
    assert driven_comfort(steady(1), step(-3.9), DT, REAR_AXLE_TO_CENTER, run_start_included=False).tolist() == [True]
    with pytest.raises(ValueError, match="at least 15 joined frames"):
        driven_comfort(steady(1), step(0.0)[:, :10], DT, REAR_AXLE_TO_CENTER, run_start_included=True)
    with pytest.raises(ValueError, match="driven"):
        driven_comfort(np.zeros((3, 10)), step(0.0), DT, REAR_AXLE_TO_CENTER, run_start_included=True)
    with pytest.raises(ValueError, match="F >= 4"):
        closed_loop_comfort(np.zeros((3, 11)), DT, REAR_AXLE_TO_CENTER)


def ego(frames: int = 21, spacing: float = DT) -> EgoState:
    states = steady(frames)
    return EgoState(
        time_s=np.arange(-(frames - 1), 1) * spacing,
        rear_axle=states[:, : StateIndex.HEADING + 1],
        velocity=states[:, StateIndex.VELOCITY_X : StateIndex.VELOCITY_Y + 1],
        acceleration=states[:, StateIndex.ACCELERATION_X : StateIndex.ACCELERATION_Y + 1],
    )


def test_driven_history_keeps_the_frames_since_the_run_start() -> None:
    history = ego()
    since = driven_history(history, run_start_s=-0.5, dt=DT)
    assert since is not None and since.starts_run and len(since.states) == 6
    np.testing.assert_array_equal(since.states[:, StateIndex.X], np.asarray(history.rear_axle)[-6:, 0])
    before = driven_history(history, run_start_s=-10.0, dt=DT)
    assert before is not None and not before.starts_run and len(before.states) == 21
    assert len(driven_states(history, since_s=5.0)) == 1  # a start after now keeps the current frame
    assert driven_history(ego(spacing=0.05), run_start_s=-0.5, dt=DT) is None  # not one step apart


def test_the_scorer_folds_driven_comfort_into_comfort_only_when_asked() -> None:
    candidates = np.concatenate([step(-3.5), step(0.0)])  # [2, 41, 11]
    scene_context = context(candidates)
    since = driven_history(ego(), run_start_s=0.0, dt=DT)  # the first step of the run
    plain = score_candidates(candidates, scene_context, ScorerConfig())
    ignored = score_candidates(candidates, scene_context, ScorerConfig(), since)
    asked = score_candidates(candidates, scene_context, ScorerConfig(driven_comfort=True), since)
    assert plain.metrics.comfortable.tolist() == [1.0, 1.0] and plain.metrics.driven_comfortable is None
    np.testing.assert_array_equal(ignored.scores, plain.scores)
    assert asked.metrics.comfortable.tolist() == [0.0, 1.0]
    assert asked.metrics.driven_comfortable is not None and asked.metrics.driven_comfortable.tolist() == [False, True]
    weights = ScorerConfig().weights()
    drop = weights["comfort"] / sum(weights.values())
    np.testing.assert_allclose(plain.scores - asked.scores, [drop * plain.metrics.multiplicative[0], 0.0], atol=1e-12)
