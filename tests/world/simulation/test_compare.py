"""Paired comparison of two results files: the bootstrap interval and the refusals."""

from __future__ import annotations

from typing import Any, Dict, Sequence

import numpy as np
import pytest

from flowdrive_planner.world.simulation.compare import (
    compare_results,
    format_comparison,
    paired_bootstrap_interval,
)


def _results(scores: Sequence[float], suite: str = "synthetic-val", reactive: bool = False, **extra: Any) -> Dict:
    types = ["changing_lane", "stopping_with_lead", "starting_left_turn"]
    scenarios = [
        {"token": f"syn_{i}", "scenario_type": types[i % 3], "score": float(s), "metrics": {}, "events": []}
        for i, s in enumerate(scores)
    ]
    return {"meta": {"planner": "p", "suite": suite, "reactive": reactive, **extra}, "scenarios": scenarios}


SCORES = np.random.default_rng(3).uniform(0.0, 1.0, 15)


def test_identical_files_give_zero_and_the_interval_zero() -> None:
    comparison = compare_results(_results(SCORES), _results(SCORES))
    assert comparison.mean_difference == 0.0 and comparison.interval == (0.0, 0.0)
    text = format_comparison(comparison)
    assert "B - A: +0.0000, 95 % bootstrap interval [+0.0000, +0.0000] (10000 paired resamples" in text
    assert "B better in 0, worse in 0, equal in 15 scenarios" in text
    assert "| all | 15 |" in text and "| changing_lane | 5 |" in text


def test_a_known_shift_gives_its_value() -> None:
    comparison = compare_results(_results(SCORES), _results(SCORES - 0.125))
    assert comparison.mean_difference == pytest.approx(-0.125)
    assert comparison.interval == pytest.approx((-0.125, -0.125))
    shifted = SCORES.copy()
    shifted[:5] += 0.3  # scenarios 0, 3, ... of each type: a mean shift of 0.1
    comparison = compare_results(_results(SCORES), _results(shifted))
    assert comparison.mean_difference == pytest.approx(0.1)
    low, high = comparison.interval
    assert 0.0 <= low < 0.1 < high <= 0.3
    assert "B better in 5, worse in 0, equal in 10 scenarios" in format_comparison(comparison)


def test_the_interval_covers_the_true_mean_difference_in_most_seeds() -> None:
    covered = 0
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        differences = 0.05 + rng.normal(0.0, 0.2, 60)  # true mean difference 0.05
        low, high = paired_bootstrap_interval(differences, resamples=2000, seed=seed)
        covered += low <= 0.05 <= high
    assert covered >= 34  # nominal 95 %: 38 of 40 expected


def test_the_bootstrap_is_reproducible_and_checks_its_input() -> None:
    values = np.random.default_rng(0).normal(size=30)
    assert paired_bootstrap_interval(values, seed=4) == paired_bootstrap_interval(values, seed=4)
    assert paired_bootstrap_interval(values, seed=4) != paired_bootstrap_interval(values, seed=5)
    with pytest.raises(ValueError, match="non-empty"):
        paired_bootstrap_interval([])


@pytest.mark.parametrize(
    ("second", "message"),
    [
        (_results(SCORES, suite="synthetic-test"), "A and B differ in suites: synthetic-val vs synthetic-test"),
        (_results(SCORES, reactive=True), "A and B differ in agent modes: non-reactive vs reactive"),
        (_results(SCORES[:12]), "A and B differ in scenarios: 3 only in A, 0 only in B .* the 12 shared"),
    ],
)
def test_mismatched_files_are_refused(second: Dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        compare_results(_results(SCORES), second)


def test_only_common_compares_the_shared_scenarios() -> None:
    comparison = compare_results(_results(SCORES), _results(SCORES[:12] + 0.01), only_common=True)
    assert len(comparison.tokens) == 12 and comparison.dropped == 3
    assert comparison.mean_difference == pytest.approx(0.01)
    assert "(3 scenarios held by one file only left out)" in format_comparison(comparison)


def test_other_refusals() -> None:
    retyped = _results(SCORES)
    retyped["scenarios"][0]["scenario_type"] = "changing_lane_to_left"
    with pytest.raises(ValueError, match="differ in the type of syn_0: changing_lane vs changing_lane_to_left"):
        compare_results(_results(SCORES), retyped)
    twice = _results(SCORES)
    twice["scenarios"].append(dict(twice["scenarios"][0]))
    with pytest.raises(ValueError, match="holds scenario syn_0 twice"):
        compare_results(twice, _results(SCORES))
    with pytest.raises(ValueError, match="share no scenario"):
        compare_results(_results(SCORES[:2]), {"scenarios": []}, only_common=True)
