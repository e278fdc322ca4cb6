"""The table of failure causes of a results file (``flowdrive simulate --output``): per scenario type, how many
scenarios scored below 1 and the kind of their first infraction; per kind, the mean time and ego speed.

A pure function of the parsed JSON, so that an existing file prints the same table as the run that wrote it.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Sequence

import numpy as np

from flowdrive_planner.world.simulation.failures import FAILURE_KINDS

__all__ = ["failure_records", "failure_table"]


def failure_records(results: Mapping[str, Any]) -> List[Mapping[str, Any]]:
    """The scenario records of a parsed results JSON; a ``ValueError`` when a record lacks the ``failure`` field
    (files written before the failure taxonomy)."""
    scenarios = results.get("scenarios") if isinstance(results, Mapping) else None
    if not isinstance(scenarios, list):
        raise ValueError("not a results file of flowdrive simulate --output: no 'scenarios' list")
    missing = sum(1 for item in scenarios if "failure" not in item)
    if missing:
        raise ValueError(
            f"{missing} of {len(scenarios)} scenarios have no 'failure' field: the file was written before failures "
            "were recorded; run flowdrive simulate --output again for the failure table"
        )
    return list(scenarios)


def _counts_table(records: Sequence[Mapping[str, Any]], kinds: Sequence[str]) -> List[str]:
    """Markdown rows: per type (and "all") the scenarios, those below 1 and the count of each first-failure kind."""
    groups: Dict[str, List[Mapping[str, Any]]] = {}
    for item in records:
        groups.setdefault(str(item["scenario_type"]), []).append(item)
    lines = ["| type | n | < 1 | " + " | ".join(kinds) + " |", "|---" * (len(kinds) + 3) + "|"]
    for name, items in [*sorted(groups.items()), ("all", list(records))]:
        failed = [item["failure"] for item in items if item["failure"] is not None]
        counts = [sum(1 for failure in failed if failure["kind"] == kind) for kind in kinds]
        lines.append(f"| {name} | {len(items)} | {len(failed)} | " + " | ".join(str(c) for c in counts) + " |")
    return lines


def _kinds_table(failures: Sequence[Mapping[str, Any]], kinds: Sequence[str]) -> List[str]:
    """Markdown rows: per kind the count, mean time [s] and mean ego speed [m/s] of the first failures."""
    lines = ["| first failure | count | mean time [s] | mean ego speed [m/s] |", "|---|---|---|---|"]
    for kind in kinds:
        items = [failure for failure in failures if failure["kind"] == kind]
        time_s = float(np.mean([failure["time_s"] for failure in items]))
        speed = float(np.mean([failure["ego_speed_mps"] for failure in items]))
        lines.append(f"| {kind} | {len(items)} | {time_s:.1f} | {speed:.2f} |")
    return lines


def failure_table(results: Mapping[str, Any]) -> str:
    """Markdown tables of the first failures of a parsed results JSON (:func:`failure_records` checks it): counts per
    scenario type and kind (only kinds that occur, in :data:`FAILURE_KINDS` order), then per kind the mean time and
    ego speed."""
    records = failure_records(results)
    failures = [item["failure"] for item in records if item["failure"] is not None]
    present = {failure["kind"] for failure in failures}
    kinds = [kind for kind in FAILURE_KINDS if kind in present] + sorted(present - set(FAILURE_KINDS))
    lines = _counts_table(records, kinds)
    if failures:
        lines += ["", *_kinds_table(failures, kinds)]
    else:
        lines += ["", f"every one of the {len(records)} scenarios scored 1"]
    return "\n".join(lines)
