"""Properties of the scorer on random scenes (hypothesis): range, permutation, duplicates, agent removal."""

from __future__ import annotations

from typing import List, Tuple

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flowdrive_planner.scoring import ScorerConfig, score_candidates
from flowdrive_planner.state_index import StateIndex

from .scenes import DT, STEPS, context, obstacle

TIMES = np.arange(STEPS) * DT
MODES = st.sampled_from(["pdm_compat", "default"])


def candidates(v0: float, motions: List[Tuple[float, float]]) -> np.ndarray:
    """Candidates from a common start (rear axle at (0, -1.75), speed v0) with (acceleration, yaw rate) each."""
    states = np.zeros((len(motions), STEPS, 11))
    for index, (accel, yaw_rate) in enumerate(motions):
        speed = np.maximum(v0 + accel * TIMES, 0.0)
        heading = yaw_rate * TIMES
        step = np.concatenate([[0.0], (speed[:-1] * DT)])
        states[index, :, StateIndex.X] = np.cumsum(step * np.cos(np.concatenate([[0.0], heading[:-1]])))
        states[index, :, StateIndex.Y] = -1.75 + np.cumsum(step * np.sin(np.concatenate([[0.0], heading[:-1]])))
        states[index, :, StateIndex.HEADING] = heading
        states[index, :, StateIndex.VELOCITY_X] = speed
        states[index, :, StateIndex.ACCELERATION_X] = np.where(speed > 0, accel, 0.0)
    return states


motion = st.tuples(st.floats(-3.0, 2.0), st.floats(-0.3, 0.3))
agent = st.tuples(
    st.floats(-20.0, 60.0), st.floats(-5.0, 5.0), st.floats(-12.0, 12.0), st.floats(-3.0, 3.0), st.booleans()
)
scene = st.tuples(st.floats(0.0, 14.0), st.lists(motion, min_size=1, max_size=6), st.lists(agent, max_size=5))


def build(v0: float, motions: List[Tuple[float, float]], agents: List[tuple]):  # type: ignore[no-untyped-def]
    states = candidates(v0, motions)
    objects = [
        obstacle(f"a{i}", x, y, velocity=(vx, vy), is_agent=is_agent, size=(4.8, 2.0) if is_agent else (0.5, 0.5))
        for i, (x, y, vx, vy, is_agent) in enumerate(agents)
    ]
    return states, objects


@settings(max_examples=25, deadline=None)
@given(scene, MODES)
def test_scores_lie_in_the_unit_interval(data: tuple, mode: str) -> None:
    states, objects = build(*data)
    result = score_candidates(states, context(states, objects), ScorerConfig(mode=mode))
    assert np.all((result.scores >= 0.0) & (result.scores <= 1.0))
    assert result.best_index == int(np.argmax(result.scores))


@settings(max_examples=25, deadline=None)
@given(scene, MODES, st.randoms(use_true_random=False))
def test_permuting_candidates_permutes_scores(data: tuple, mode: str, rng) -> None:  # type: ignore[no-untyped-def]
    states, objects = build(*data)
    order = list(range(states.shape[0]))
    rng.shuffle(order)
    config = ScorerConfig(mode=mode)
    base = score_candidates(states, context(states, objects), config)
    permuted = score_candidates(states[order], context(states, objects), config)
    np.testing.assert_allclose(permuted.scores, base.scores[order], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(permuted.metrics.no_at_fault_collision, base.metrics.no_at_fault_collision[order])


@settings(max_examples=25, deadline=None)
@given(scene, MODES)
def test_duplicate_candidates_get_equal_scores(data: tuple, mode: str) -> None:
    states, objects = build(*data)
    doubled = np.concatenate([states, states[:1]])
    result = score_candidates(doubled, context(doubled, objects), ScorerConfig(mode=mode))
    np.testing.assert_allclose(result.scores[-1], result.scores[0], rtol=0, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(scene)
def test_removing_every_agent_never_lowers_the_collision_term(data: tuple) -> None:
    states, objects = build(*data)
    with_agents = score_candidates(states, context(states, objects))
    without = score_candidates(states, context(states, []))
    assert np.all(without.metrics.no_at_fault_collision >= with_agents.metrics.no_at_fault_collision)
    assert np.all(without.metrics.no_at_fault_collision == 1.0)
    assert np.all(without.metrics.time_to_collision >= with_agents.metrics.time_to_collision)
