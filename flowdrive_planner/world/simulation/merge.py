"""Results files of one evaluation split into parts (``--types`` chunks, machines, resumed runs) joined into one.

The parts must agree on everything that decides a score: planner, suite, map style, agent mode, thread count and
the planner-step preset and overrides (where the files record them); a scenario may appear in one part only. The
merged file lists the parts' scenarios in order, recomputes the per-type table, sums ``seconds`` and records the
part files under ``meta.merged_from``; every reader of a results file reads it.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Sequence

from flowdrive_planner.world.simulation.score import type_rows

__all__ = ["MERGE_KEYS", "merge_results"]

MERGE_KEYS = (  # meta that must agree (where both parts record it)
    "planner",
    "suite",
    "map_style",
    "reactive",
    "threads",
    "core",
    "core_set",
    "checkpoint",
    "planner_seed",
)


def merge_results(parts: Sequence[Mapping[str, Any]], names: Sequence[str]) -> Dict[str, Any]:
    """One parsed results file from ``parts`` (parsed files, named ``names`` in messages).

    Raises:
        ValueError: fewer than two parts, a part that is not a results file, parts that disagree on a
            :data:`MERGE_KEYS` entry both record, or a scenario token in two parts.
    """
    if len(parts) != len(names) or len(parts) < 2:
        raise ValueError(f"merge_results: expected >= 2 parts with one name each, got {len(parts)} / {len(names)}")
    owner: Dict[str, str] = {}
    scenarios: List[Mapping[str, Any]] = []
    meta: Dict[str, Any] = {}
    seconds = 0.0
    for part, name in zip(parts, names):
        items = part.get("scenarios") if isinstance(part, Mapping) else None
        if not isinstance(items, list):
            raise ValueError(f"{name} is not a results file of flowdrive simulate --output: no 'scenarios' list")
        part_meta = dict(part.get("meta") or {})
        for key in MERGE_KEYS:
            if key in part_meta and key in meta and part_meta[key] != meta[key]:
                raise ValueError(
                    f"{name} differs from the parts before it in {key}: {part_meta[key]!r} vs {meta[key]!r}"
                )
            if key in part_meta:
                meta[key] = part_meta[key]
        seconds += float(part_meta.get("seconds", 0.0))
        for item in items:
            token = str(item["token"])
            if token in owner:
                raise ValueError(f"scenario {token} is in {owner[token]} and in {name}")
            owner[token] = name
            scenarios.append(item)
    meta.update(scenarios=len(scenarios), seconds=round(seconds, 1), merged_from=list(names))
    table = type_rows([(str(s["scenario_type"]), float(s["score"]), s["metrics"]) for s in scenarios])
    return {"meta": meta, "types": table, "scenarios": scenarios}
