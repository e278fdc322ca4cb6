"""Paired comparison of two results files of one suite (``flowdrive simulate --output``): scenarios paired by token,
the mean difference B - A with a paired bootstrap interval, per type, and the counts of better / worse / equal.

Pure functions of the parsed JSON (numpy only). Files of different suites, agent modes or scenario sets are refused
with one line naming the difference; ``only_common`` compares the scenarios both files hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import numpy as np

__all__ = ["PairedComparison", "compare_results", "format_comparison", "paired_bootstrap_interval"]

TIE_TOLERANCE = 1e-9
"""Scores closer than this count as equal."""


def paired_bootstrap_interval(
    differences: Sequence[float], resamples: int = 10_000, seed: int = 0, level: float = 0.95
) -> Tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``differences`` ``[n]`` (paired: whole scenarios resampled with
    replacement, ``resamples`` times, from ``numpy.random.default_rng(seed)``), at confidence ``level``."""
    values = np.asarray(differences, dtype=np.float64)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"paired_bootstrap_interval: expected a non-empty [n] array, got shape {list(values.shape)}")
    if resamples < 1 or not 0.0 < level < 1.0:
        raise ValueError(
            f"paired_bootstrap_interval: expected resamples >= 1 and 0 < level < 1, got {resamples}, {level}"
        )
    rng = np.random.default_rng(seed)
    chunk = max(1, 2_000_000 // values.size)
    means = np.concatenate(
        [
            values[rng.integers(0, values.size, size=(min(chunk, resamples - start), values.size))].mean(axis=1)
            for start in range(0, resamples, chunk)
        ]
    )
    low, high = np.quantile(means, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(low) + 0.0, float(high) + 0.0


@dataclass(frozen=True)
class PairedComparison:
    """Two results files paired by scenario token.

    Attributes:
        names: labels of A and B (their planners or paths).
        tokens / types: ``[n]`` the paired scenarios (in A's order) and their types.
        first / second: ``[n]`` their scores in A and B.
        mean_difference: mean of ``second - first``.
        interval: its bootstrap interval at ``level`` from ``resamples`` resamples with ``seed``.
        dropped: scenarios of either file left out by ``only_common``.
    """

    names: Tuple[str, str]
    tokens: Tuple[str, ...]
    types: Tuple[str, ...]
    first: np.ndarray
    second: np.ndarray
    mean_difference: float
    interval: Tuple[float, float]
    level: float
    resamples: int
    seed: int
    dropped: int = 0


def _scores_by_token(results: Mapping[str, Any], label: str) -> Dict[str, Tuple[str, float]]:
    """Token -> (scenario type, score) of one parsed results file."""
    scenarios = results.get("scenarios") if isinstance(results, Mapping) else None
    if not isinstance(scenarios, list):
        raise ValueError(f"{label} is not a results file of flowdrive simulate --output: no 'scenarios' list")
    table: Dict[str, Tuple[str, float]] = {}
    for item in scenarios:
        token = str(item["token"])
        if token in table:
            raise ValueError(f"{label} holds scenario {token} twice")
        table[token] = (str(item["scenario_type"]), float(item["score"]))
    return table


def _check_meta(first: Mapping[str, Any], second: Mapping[str, Any], names: Tuple[str, str]) -> None:
    """Refuse files of different suites or agent modes (where both files record them)."""
    meta = (first.get("meta") or {}, second.get("meta") or {})
    for key, what in (("suite", "suites"), ("reactive", "agent modes")):
        if key in meta[0] and key in meta[1] and meta[0][key] != meta[1][key]:
            values = [("reactive" if m[key] else "non-reactive") if key == "reactive" else m[key] for m in meta]
            raise ValueError(f"{names[0]} and {names[1]} differ in {what}: {values[0]} vs {values[1]}")


def compare_results(
    first: Mapping[str, Any],
    second: Mapping[str, Any],
    names: Tuple[str, str] = ("A", "B"),
    only_common: bool = False,
    resamples: int = 10_000,
    seed: int = 0,
    level: float = 0.95,
) -> PairedComparison:
    """Pair two parsed results files by token and compare their scores (B = ``second`` minus A = ``first``)."""
    _check_meta(first, second, names)
    a, b = _scores_by_token(first, names[0]), _scores_by_token(second, names[1])
    only_a, only_b = [t for t in a if t not in b], [t for t in b if t not in a]
    if (only_a or only_b) and not only_common:
        shown = ", ".join((only_a or only_b)[:3]) + (", ..." if len(only_a or only_b) > 3 else "")
        raise ValueError(
            f"{names[0]} and {names[1]} differ in scenarios: {len(only_a)} only in {names[0]}, {len(only_b)} only in "
            f"{names[1]} (e.g. {shown}); --only-common compares the {len(a) - len(only_a)} shared"
        )
    tokens = tuple(t for t in a if t in b)
    if not tokens:
        raise ValueError(f"{names[0]} and {names[1]} share no scenario")
    mistyped = [t for t in tokens if a[t][0] != b[t][0]]
    if mistyped:
        token = mistyped[0]
        raise ValueError(f"{names[0]} and {names[1]} differ in the type of {token}: {a[token][0]} vs {b[token][0]}")
    first_scores = np.array([a[t][1] for t in tokens])
    second_scores = np.array([b[t][1] for t in tokens])
    differences = second_scores - first_scores
    return PairedComparison(
        names=names,
        tokens=tokens,
        types=tuple(a[t][0] for t in tokens),
        first=first_scores,
        second=second_scores,
        mean_difference=float(np.mean(differences)) + 0.0,
        interval=paired_bootstrap_interval(differences, resamples, seed, level),
        level=level,
        resamples=resamples,
        seed=seed,
        dropped=len(only_a) + len(only_b),
    )


def _outcomes(first: np.ndarray, second: np.ndarray) -> Tuple[int, int, int]:
    """Counts of B better / worse / equal (within :data:`TIE_TOLERANCE`)."""
    difference = second - first
    better = int(np.count_nonzero(difference > TIE_TOLERANCE))
    worse = int(np.count_nonzero(difference < -TIE_TOLERANCE))
    return better, worse, difference.size - better - worse


def format_comparison(comparison: PairedComparison) -> str:
    """The summary lines and a markdown table per scenario type (and "all")."""
    name_a, name_b = comparison.names
    low, high = comparison.interval
    better, worse, equal = _outcomes(comparison.first, comparison.second)
    n = len(comparison.tokens)
    lines: List[str] = [
        f"A = {name_a}: mean {float(np.mean(comparison.first)):.4f} over {n} scenarios",
        f"B = {name_b}: mean {float(np.mean(comparison.second)):.4f}",
        f"B - A: {comparison.mean_difference:+.4f}, {100 * comparison.level:g} % bootstrap interval "
        f"[{low:+.4f}, {high:+.4f}] ({comparison.resamples} paired resamples of scenarios, seed {comparison.seed})",
        f"B better in {better}, worse in {worse}, equal in {equal} scenarios",
    ]
    if comparison.dropped:
        lines.append(f"({comparison.dropped} scenarios held by one file only left out)")
    lines += ["", "| type | n | mean A | mean B | B - A | better | worse | equal |", "|---" * 8 + "|"]
    types = np.array(comparison.types)
    for name in [*sorted(set(comparison.types)), "all"]:
        rows = np.ones(n, dtype=bool) if name == "all" else types == name
        a, b = comparison.first[rows], comparison.second[rows]
        counts = " | ".join(str(c) for c in _outcomes(a, b))
        mean_a, mean_b = float(np.mean(a)), float(np.mean(b))
        lines.append(
            f"| {name} | {int(rows.sum())} | {mean_a:.4f} | {mean_b:.4f} | {mean_b - mean_a + 0.0:+.4f} | {counts} |"
        )
    return "\n".join(lines)
