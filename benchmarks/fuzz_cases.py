"""The defect classes of ``benchmarks/fuzz.py`` (:data:`CLASSES`, in round-robin order): the value-level mutations
(``fuzz_value_mutations.py``), the structure-level ones (``fuzz_structure_mutations.py``) and :func:`mixed`; each
edits the :class:`~fuzz_scenes.Parts` of a base scene (``fuzz_scenes.py``) with its variant drawn from a numpy
generator."""

from __future__ import annotations

import contextlib
from typing import Callable, Dict, Optional

from fuzz_scenes import Parts, Rng
from fuzz_structure_mutations import (
    crowding,
    degenerate_lanes,
    duplicates_and_links,
    ego_off_map,
    empty_map,
    frameless_agents,
    huge_counts,
    missing_route,
    odd_lights,
    odd_vehicle,
)
from fuzz_value_mutations import (
    absurd_magnitude,
    nan_after,
    nan_before,
    plausible_extremes,
    string_types,
    time_anomalies,
    wrong_dtypes_shapes,
)

from flowdrive_planner.scene import Scene

Mutation = Callable[[Parts, Rng], Optional[Callable[[Scene, Parts], None]]]
"""Edits ``parts`` before construction; may return a hook that writes into the scene / the parts afterwards."""


def mixed(parts: Parts, rng: Rng) -> Optional[Callable[[Scene, Parts], None]]:
    """Two or three mutations of the other classes, one after the other (the last write hook kept; a mutation that
    cannot apply to what an earlier one left, e.g. ids of a ``None`` track list, is skipped)."""
    names = [name for name in CLASSES if name != "mixed"]
    hook = None
    for index in rng.choice(len(names), size=int(rng.integers(2, 4)), replace=False):
        with contextlib.suppress(TypeError, ValueError, IndexError, KeyError, AttributeError):
            hook = CLASSES[names[int(index)]](parts, rng) or hook
    return hook


CLASSES: Dict[str, Mutation] = {
    "nan_before_construction": nan_before,
    "nan_after_construction": nan_after,
    "absurd_magnitude": absurd_magnitude,
    "plausible_extremes": plausible_extremes,
    "frameless_agents": frameless_agents,
    "degenerate_lanes": degenerate_lanes,
    "empty_map": empty_map,
    "missing_route": missing_route,
    "huge_counts": huge_counts,
    "wrong_dtypes_shapes": wrong_dtypes_shapes,
    "string_types": string_types,
    "time_anomalies": time_anomalies,
    "odd_traffic_lights": odd_lights,
    "ego_off_map": ego_off_map,
    "odd_vehicle": odd_vehicle,
    "duplicates_and_links": duplicates_and_links,
    "crowding": crowding,
    "mixed": mixed,
}
