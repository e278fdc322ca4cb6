"""Typed inputs of the scorer: everything it needs to know about the world, in global coordinates.

Both the PDM fixture loader (:mod:`flowdrive_planner.scoring.pdm_fixture`) and the Scene-based builder
(:mod:`flowdrive_planner.scoring.forecast`) produce a :class:`ScoringContext`; the scorer never sees devkit objects.
Units: metres, seconds, radians (counter-clockwise from +x), m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import FrozenSet, Iterable, Optional, Tuple, cast

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.state_index import NUM_STATE_CHANNELS
from flowdrive_planner.validation import check_array

__all__ = ["DrivableArea", "ObstacleForecast", "RedLights", "ScoringContext"]


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


def _check_polygons(name: str, polygons: Iterable[object]) -> Tuple[Polygon, ...]:
    result = tuple(polygons)
    for index, polygon in enumerate(result):
        if not isinstance(polygon, Polygon):
            raise ValueError(f"{name}[{index}]: expected a shapely Polygon, got {type(polygon).__name__}")
    return result


@dataclass(frozen=True, eq=False)
class ObstacleForecast:
    """Forecast footprints of ``M`` obstacles (agents and static objects) over ``S`` steps of ``dt``.

    Step ``s`` is time ``s * dt`` from now; any zero-order hold (PDM holds each map for two steps) is already
    applied, i.e. ``corners[s]`` is what occupies the world at step ``s``. The scorer needs
    ``S >= T + 1 + max TTC offset`` steps (50 for 41 states and the 0.9 s TTC look-ahead).

    Attributes:
        tokens: ``M`` unique identifiers.
        corners: ``[S, M, 4, 2]`` box corners [m] (front-left, rear-left, rear-right, front-right).
        is_agent: ``[M]`` True for vehicles, pedestrians and bicycles: an at-fault hit gives NC = 0, else 0.5.
        is_stopped: ``[M]`` True when the object counts as stopped (static objects always; agents with
            speed <= 0.05 m/s), which makes any collision with it at fault unless ego is stopped.
        types: ``M`` type names (e.g. ``"VEHICLE"``), for reports only.
    """

    tokens: Tuple[str, ...]
    corners: np.ndarray
    is_agent: np.ndarray
    is_stopped: np.ndarray
    types: Tuple[str, ...] = ()

    def __post_init__(self) -> None:
        tokens = tuple(str(token) for token in self.tokens)
        if len(set(tokens)) != len(tokens):
            raise ValueError(f"ObstacleForecast.tokens: expected unique tokens, got {len(tokens)} with duplicates")
        count = len(tokens)
        _set(self, "tokens", tokens)
        corners = check_array("ObstacleForecast.corners", self.corners, (None, count, 4, 2))
        if corners.shape[0] < 1:
            raise ValueError("ObstacleForecast.corners: expected at least one forecast step, got 0")
        _set(self, "corners", corners)
        _set(self, "is_agent", check_array("ObstacleForecast.is_agent", self.is_agent, (count,), dtype=bool))
        _set(self, "is_stopped", check_array("ObstacleForecast.is_stopped", self.is_stopped, (count,), dtype=bool))
        types = tuple(str(kind) for kind in self.types) if self.types else ("UNKNOWN",) * count
        if len(types) != count:
            raise ValueError(f"ObstacleForecast.types: expected {count} names, got {len(types)}")
        _set(self, "types", types)

    @classmethod
    def empty(cls, num_steps: int = 50) -> ObstacleForecast:
        """No obstacles over ``num_steps`` steps."""
        return cls((), np.zeros((num_steps, 0, 4, 2)), np.zeros(0, bool), np.zeros(0, bool))

    def __len__(self) -> int:
        return len(self.tokens)

    @property
    def num_steps(self) -> int:
        """Number of forecast steps ``S``."""
        return int(self.corners.shape[0])

    def without(self, keep: np.ndarray) -> ObstacleForecast:
        """The forecast restricted to the obstacles where ``keep`` ``[M]`` is True."""
        keep = np.asarray(keep, dtype=bool)
        return ObstacleForecast(
            tuple(token for token, kept in zip(self.tokens, keep) if kept),
            self.corners[:, keep],
            self.is_agent[keep],
            self.is_stopped[keep],
            tuple(kind for kind, kept in zip(self.types, keep) if kept),
        )


@dataclass(frozen=True, eq=False)
class DrivableArea:
    """The drivable polygons around ego (lanes, lane connectors, car parks within the map radius).

    A point on a polygon's boundary counts as outside it (the reference scorer's ``contains`` semantics).

    Attributes:
        ids: ``D`` map ids.
        polygons: ``D`` shapely polygons.
        on_route: ``[D]`` True for the lanes and connectors of the route (driving-direction metric).
        speed_limit_mps: ``[D]`` speed limit [m/s]; NaN where the map has none (car parks, unknown).
        surface: further drivable polygons that are not lanes (the map's roadblock, intersection and car-park
            areas, ``forecast.map_drivable_area``): a corner inside one is on the drivable area, and nothing else
            (lanes, route, speed limits) reads them. Empty in PDM.
    """

    ids: Tuple[str, ...]
    polygons: Tuple[Polygon, ...]
    on_route: np.ndarray
    speed_limit_mps: Optional[np.ndarray] = None
    surface: Tuple[Polygon, ...] = ()

    def __post_init__(self) -> None:
        ids = tuple(str(area_id) for area_id in self.ids)
        count = len(ids)
        _set(self, "ids", ids)
        polygons = _check_polygons("DrivableArea.polygons", self.polygons)
        if len(polygons) != count:
            raise ValueError(f"DrivableArea.polygons: expected {count} polygons (one per id), got {len(polygons)}")
        _set(self, "polygons", polygons)
        _set(self, "on_route", check_array("DrivableArea.on_route", self.on_route, (count,), dtype=bool))
        if self.speed_limit_mps is None:
            limits = np.full(count, np.nan)
        else:
            limits = check_array("DrivableArea.speed_limit_mps", self.speed_limit_mps, (count,), finite=False)
            if np.any(limits[np.isfinite(limits)] < 0) or np.any(np.isinf(limits)):
                raise ValueError("DrivableArea.speed_limit_mps: expected finite values >= 0 or NaN")
        _set(self, "speed_limit_mps", limits)
        surface = _check_polygons("DrivableArea.surface", self.surface)
        _set(self, "surface", surface)
        for polygon in polygons + surface:
            shapely.prepare(polygon)

    @classmethod
    def empty(cls) -> DrivableArea:
        """No drivable area (every pose is off-road)."""
        return cls((), (), np.zeros(0, bool))

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def limits_mps(self) -> np.ndarray:
        """``[D]`` speed limits [m/s] (NaN where none)."""
        return cast(np.ndarray, self.speed_limit_mps)


@dataclass(frozen=True, eq=False)
class RedLights:
    """Lane connectors of the route whose light is red now.

    Attributes:
        lane_ids: ``R`` lane-connector ids.
        polygons: ``R`` connector polygons; entering one is a red-light violation (default scorer mode).
    """

    lane_ids: Tuple[str, ...] = ()
    polygons: Tuple[Polygon, ...] = ()

    def __post_init__(self) -> None:
        lane_ids = tuple(str(lane_id) for lane_id in self.lane_ids)
        polygons = _check_polygons("RedLights.polygons", self.polygons)
        if len(polygons) != len(lane_ids):
            raise ValueError(f"RedLights.polygons: expected {len(lane_ids)} polygons, got {len(polygons)}")
        _set(self, "lane_ids", lane_ids)
        _set(self, "polygons", polygons)

    def __len__(self) -> int:
        return len(self.lane_ids)


@dataclass(frozen=True, eq=False)
class ScoringContext:
    """One scoring instant.

    Attributes:
        ego_state: ``[11]`` current ego state (:class:`~flowdrive_planner.state_index.StateIndex` order).
        obstacles: forecast obstacle footprints.
        drivable_area: drivable polygons with route flags and speed limits.
        centerline: ``[P, 2]`` route centreline [m] (progress is measured along it), ``P >= 2``.
        intersections: intersection polygons (TTC's in-intersection rule tests the rear axle against them).
        red_lights: red on-route lane connectors.
        collided_tokens: obstacles ego already overlapped before now; every metric ignores them.
        vehicle: ego geometry.
        dt: step between states and forecast steps [s].
    """

    ego_state: np.ndarray
    obstacles: ObstacleForecast
    drivable_area: DrivableArea
    centerline: np.ndarray
    intersections: Tuple[Polygon, ...] = ()
    red_lights: RedLights = field(default_factory=RedLights)
    collided_tokens: FrozenSet[str] = frozenset()
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    dt: float = 0.1

    def __post_init__(self) -> None:
        _set(self, "ego_state", check_array("ScoringContext.ego_state", self.ego_state, (NUM_STATE_CHANNELS,)))
        for name, expected in (
            ("obstacles", ObstacleForecast),
            ("drivable_area", DrivableArea),
            ("red_lights", RedLights),
            ("vehicle", VehicleParameters),
        ):
            value = getattr(self, name)
            if not isinstance(value, expected):
                raise ValueError(f"ScoringContext.{name}: expected {expected.__name__}, got {type(value).__name__}")
        centerline = check_array("ScoringContext.centerline", self.centerline, (None, None))
        if centerline.shape[0] < 2 or centerline.shape[1] not in (2, 3):
            raise ValueError(
                f"ScoringContext.centerline: expected shape [P >= 2, 2 or 3], got {list(centerline.shape)}"
            )
        _set(self, "centerline", centerline[:, :2])
        _set(self, "intersections", _check_polygons("ScoringContext.intersections", self.intersections))
        for polygon in self.intersections:
            shapely.prepare(polygon)
        _set(self, "collided_tokens", frozenset(str(token) for token in self.collided_tokens))
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"ScoringContext.dt: expected a positive step [s], got {self.dt}")
        _set(self, "dt", float(self.dt))

    @property
    def centerline_string(self) -> LineString:
        """The centreline as a shapely LineString (built on first use)."""
        cached = self.__dict__.get("_centerline_string")
        if cached is None:
            cached = LineString(self.centerline)
            shapely.prepare(cached)
            self.__dict__["_centerline_string"] = cached
        return cached
