"""Loader for the PDM scorer parity fixtures (``<reference>/pdm_fixtures/*.json``, format version 1).

Each fixture is one scoring instant scored by tuplan_garage's PDMSimulator + PDMScorer: this module turns it
into a :class:`~flowdrive_planner.scoring.context.ScoringContext` plus the candidates and the reference results,
so that tests and benchmarks can compare our scorer and tracker with the reference.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np
from shapely.geometry import Polygon

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.scoring.context import DrivableArea, ObstacleForecast, RedLights, ScoringContext

__all__ = [
    "FIXTURE_NAMES",
    "PDMFixture",
    "default_reference_dir",
    "fixture_dir",
    "load_pdm_fixture",
]

FIXTURE_NAMES: Tuple[str, ...] = ("lead_it060", "parked_it005", "red_it020", "leftturn_it060")
REFERENCE_DIR_ENV = "FLOWDRIVE_REFERENCE_DIR"

# Per-candidate result arrays of a fixture, [K] unless noted; times [s] with NaN -> inf for "none".
_RESULT_KEYS = (
    "scores",
    "no_at_fault_collision",
    "drivable_area_compliance",
    "driving_direction_compliance",
    "multiplicative",
    "progress_raw",
    "ego_progress",
    "time_to_collision",
    "comfortable",
    "comfort_checks",
    "time_to_at_fault_collision_s",
    "time_to_ttc_infraction_s",
    "ego_areas",
)


def default_reference_dir() -> Path:
    """``$FLOWDRIVE_REFERENCE_DIR`` if set, else ``../shared/reference`` relative to the repository root."""
    override = os.environ.get(REFERENCE_DIR_ENV)
    if override:
        return Path(override)
    return Path(__file__).resolve().parents[2].parent / "shared" / "reference"


def fixture_dir(reference_dir: Optional[Path] = None) -> Path:
    """Folder holding the PDM fixtures."""
    return Path(reference_dir or default_reference_dir()) / "pdm_fixtures"


@dataclass(frozen=True, eq=False)
class PDMFixture:
    """One fixture: the scoring context, the candidates and tuplan_garage's results.

    Attributes:
        name: fixture name (file stem).
        context: scorer inputs.
        candidate_poses: ``[K, T, 3]`` candidates in the ego frame (x forward, y left, heading) at dt .. T dt.
        proposal_states: ``[K, T+1, 11]`` candidates as states before simulation (row 0 = current ego).
        simulated_states: ``[K, T+1, 11]`` after the reference LQR + bicycle: what the reference scored.
        results: reference metrics by key (see the fixture README); times in seconds, ``inf`` for none.
        collision_events: reference collision events (candidate, step, token, type, at_fault).
        best_index: reference best candidate (first on ties).
        emergency_brake: reference emergency-brake decision.
        rear_axle_in_intersection: ``[K, T+1]`` the reference's in-intersection test on the simulated states.
    """

    name: str
    context: ScoringContext
    candidate_poses: np.ndarray
    proposal_states: np.ndarray
    simulated_states: np.ndarray
    results: Dict[str, np.ndarray]
    collision_events: Tuple[Dict[str, Any], ...]
    best_index: int
    emergency_brake: bool
    rear_axle_in_intersection: np.ndarray


def _polygon(entry: Mapping[str, Any]) -> Polygon:
    return Polygon(np.asarray(entry["exterior"], dtype=np.float64))


def _fixture_polygons(entries: List[Mapping[str, Any]]) -> Tuple[Polygon, ...]:
    return tuple(_polygon(entry) for entry in entries)


def _times(values: List[Optional[float]]) -> np.ndarray:
    return np.array([np.inf if value is None else float(value) for value in values], dtype=np.float64)


def _context(data: Mapping[str, Any]) -> ScoringContext:
    vehicle_data = data["vehicle"]
    vehicle = VehicleParameters(
        width=vehicle_data["width"],
        front_length=vehicle_data["front_length"],
        rear_length=vehicle_data["rear_length"],
        wheel_base=vehicle_data["wheel_base"],
        rear_axle_to_center=vehicle_data["rear_axle_to_center"],
        cog_position_from_rear_axle=vehicle_data["cog_position_from_rear_axle"],
        height=vehicle_data["height"],
    )
    objects = data["objects"]
    count = len(objects["tokens"])
    corners = np.asarray(data["forecast"]["corners"], dtype=np.float64).reshape(-1, count, 4, 2)
    obstacles = ObstacleForecast(
        tokens=tuple(objects["tokens"]),
        corners=corners,
        is_agent=np.asarray(objects["is_agent"], dtype=bool),
        is_stopped=np.asarray(objects["is_stopped"], dtype=bool),
        types=tuple(objects["types"]),
    )
    lanes = data["route"]["lanes"]
    limits = {
        str(lane_id): np.nan if limit is None else float(limit)
        for lane_id, limit in zip(lanes["ids"], lanes["speed_limit_mps"])
    }
    area = data["drivable_area"]
    drivable = DrivableArea(
        ids=tuple(area["ids"]),
        polygons=_fixture_polygons(area["polygons"]),
        on_route=np.asarray(area["on_route"], dtype=bool),
        speed_limit_mps=np.array([limits.get(str(area_id), np.nan) for area_id in area["ids"]]),
    )
    red = data["red_lights"]
    return ScoringContext(
        ego_state=np.asarray(data["ego"]["state_array"], dtype=np.float64),
        obstacles=obstacles,
        drivable_area=drivable,
        centerline=np.asarray(data["centerline"]["path"], dtype=np.float64)[:, :2],
        intersections=_fixture_polygons(data["intersections"]["polygons"]),
        red_lights=RedLights(tuple(red["lane_connector_ids"]), _fixture_polygons(red["polygons"])),
        collided_tokens=frozenset(data["collided_track_ids"]),
        vehicle=vehicle,
        dt=float(data["meta"]["proposal_sampling"]["interval_length"]),
    )


def load_pdm_fixture(name: str, reference_dir: Optional[Path] = None) -> PDMFixture:
    """Load fixture ``name`` (e.g. ``"lead_it060"``) from ``<reference_dir>/pdm_fixtures/<name>.json``.

    Raises:
        FileNotFoundError: when the fixture file is absent.
        ValueError: when the file is not a version-1 PDM candidate fixture.
    """
    path = fixture_dir(reference_dir) / f"{name}.json"
    with open(path, encoding="utf-8") as handle:
        data = json.load(handle)
    if data.get("format") != "pdm_candidate_fixture" or data.get("format_version") != 1:
        raise ValueError(
            f"{path}: expected format 'pdm_candidate_fixture' version 1, "
            f"got {data.get('format')!r} version {data.get('format_version')!r}"
        )
    raw = data["results"]
    results: Dict[str, np.ndarray] = {}
    for key in _RESULT_KEYS:
        if key.endswith("_s"):
            results[key] = _times(raw[key])
        else:
            results[key] = np.asarray(raw[key], dtype=bool if key in ("comfort_checks", "ego_areas") else np.float64)
    return PDMFixture(
        name=name,
        context=_context(data),
        candidate_poses=np.asarray(data["candidates"]["poses"], dtype=np.float64),
        proposal_states=np.asarray(data["proposal_states"], dtype=np.float64),
        simulated_states=np.asarray(data["simulated_states"], dtype=np.float64),
        results=results,
        collision_events=tuple(raw["collision_events"]),
        best_index=int(raw["best_index"]),
        emergency_brake=bool(raw["emergency_brake"]["triggered"]),
        rear_axle_in_intersection=np.asarray(data["sim_rear_axle_in_intersection"], dtype=bool),
    )
