"""Route repair over the devkit roadblock graph: :class:`RouteCorrector`.

nuPlan's mission route (``scenario.get_route_roadblock_ids()``) mixes roadblocks and roadblock connectors and may
repeat ids, start behind or beside the ego, skip blocks, or loop back through an intersection. The repair
(``reference/flowdrive_official.md`` §1.6, ``reference/devkit_pdm.md`` A.4) is:

1. drop repeated and unknown ids, keeping the order;
2. find the roadblocks the ego is in: those within ``search_radius_m`` of the rear axle (else the nearest roadblock
   and roadblock connector) that hold a lane whose baseline passes within ``max_displacement_m`` of the rear axle
   with a heading error below ``max_heading_error_rad``;
3. if none of them is on the route, search backwards from the first route block (``backward_depth`` blocks) for
   one of them and prepend the path; failing that, search forwards from them (``forward_depth`` blocks) to one of
   the first three route blocks and splice the path in;
4. fill every gap between consecutive route blocks that are not linked with a forward search (``gap_depth``);
5. cut the route where a roadblock connector overlaps an earlier connector by more than ``loop_overlap_m2`` (the
   route passes the same intersection twice).

Only the public map API is used (``get_map_object``, ``get_proximal_map_objects``,
``get_distance_to_nearest_map_object``, and the edges of the map objects).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Set, Tuple

import numpy as np
from nuplan.common.actor_state.state_representation import Point2D
from nuplan.common.maps.abstract_map import AbstractMap
from nuplan.common.maps.maps_datatypes import SemanticMapLayer
from shapely.geometry import Point

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.validation import check_fields, check_int, check_positive

__all__ = ["RouteCorrectionConfig", "RouteCorrector", "bfs_path"]

LOG = logging.getLogger(__name__)

_BLOCK_LAYERS = (SemanticMapLayer.ROADBLOCK, SemanticMapLayer.ROADBLOCK_CONNECTOR)


@dataclass(frozen=True)
class RouteCorrectionConfig:
    """Thresholds of the route repair (units in the comments)."""

    search_radius_m: float = 1.0  # [m] roadblocks this close to the rear axle are candidates for ego's block
    max_heading_error_rad: float = math.pi / 4  # [rad] ego heading vs the nearest baseline direction
    max_displacement_m: float = 3.0  # [m] ego rear axle vs the nearest baseline point
    backward_depth: int = 15  # [blocks] backward search from the first route block
    forward_depth: int = 30  # [blocks] forward search from ego's block to the first three route blocks
    gap_depth: int = 30  # [blocks] forward search between two unlinked consecutive route blocks
    loop_overlap_m2: float = 1.0  # [m^2] connector overlap that marks a loop

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_positive, ("search_radius_m", "max_heading_error_rad", "max_displacement_m"))
        check_positive("RouteCorrectionConfig.loop_overlap_m2", self.loop_overlap_m2)
        check_fields(self, check_int, ("backward_depth", "forward_depth", "gap_depth"), minimum=1)


def bfs_path(start: str, targets: Set[str], neighbours: Any, max_depth: int) -> Optional[List[str]]:
    """Shortest block path ``[start, ..., target]`` (ids) to any id in ``targets``, or None.

    ``neighbours(block_id) -> List[str]`` gives the next ids (outgoing edges for a forward search, incoming for a
    backward one). At most ``max_depth`` edges are followed. Ties go to the first neighbour listed.
    """
    if start in targets:
        return [start]
    parents: Dict[str, Optional[str]] = {start: None}
    queue = deque([(start, 0)])
    while queue:
        node, depth = queue.popleft()
        if depth >= max_depth:
            continue
        for nxt in neighbours(node):
            if nxt in parents:
                continue
            parents[nxt] = node
            if nxt in targets:
                path = [nxt]
                parent = parents[nxt]
                while parent is not None:
                    path.append(parent)
                    parent = parents[parent]
                return path[::-1]
            queue.append((nxt, depth + 1))
    return None


def _nearest_on_polyline(points: np.ndarray, point: np.ndarray) -> Tuple[float, float]:
    """``(distance [m], tangent heading [rad])`` of the point of ``points [P, 2]`` nearest to ``point [2]``."""
    start, segment = points[:-1], np.diff(points, axis=0)
    length2 = np.einsum("ij,ij->i", segment, segment)
    valid = length2 > 1e-12
    if not np.any(valid):
        return float(np.linalg.norm(points[0] - point)), 0.0
    start, segment, length2 = start[valid], segment[valid], length2[valid]
    ratio = np.clip(np.einsum("ij,ij->i", point - start, segment) / length2, 0.0, 1.0)
    nearest = start + ratio[:, None] * segment
    distances = np.linalg.norm(nearest - point, axis=-1)
    index = int(np.argmin(distances))
    return float(distances[index]), float(np.arctan2(segment[index, 1], segment[index, 0]))


class RouteCorrector:
    """Repairs route roadblock ids on one map (roadblock look-ups are cached; make one per scenario).

    Args:
        map_api: the devkit map.
        config: thresholds.
    """

    def __init__(self, map_api: AbstractMap, config: Optional[RouteCorrectionConfig] = None) -> None:
        self.map_api = map_api
        self.config = config if config is not None else RouteCorrectionConfig()
        self._blocks: Dict[str, Any] = {}
        self._layers: Dict[str, SemanticMapLayer] = {}

    # ----------------------------------------------------------------------------------------------------------------
    def block(self, block_id: str) -> Optional[Any]:
        """The roadblock or roadblock connector with ``block_id`` (None if the map has neither)."""
        if block_id not in self._blocks:
            found = None
            for layer in _BLOCK_LAYERS:
                try:
                    found = self.map_api.get_map_object(block_id, layer)
                except (ValueError, KeyError, AssertionError):
                    found = None
                if found is not None:
                    self._layers[block_id] = layer
                    break
            self._blocks[block_id] = found
        return self._blocks[block_id]

    def is_connector(self, block_id: str) -> bool:
        """True when ``block_id`` is a roadblock connector (an intersection block)."""
        return self.block(block_id) is not None and self._layers.get(block_id) == SemanticMapLayer.ROADBLOCK_CONNECTOR

    def _outgoing(self, block_id: str) -> List[str]:
        block = self.block(block_id)
        return [] if block is None else [str(edge.id) for edge in block.outgoing_edges]

    def _incoming(self, block_id: str) -> List[str]:
        block = self.block(block_id)
        return [] if block is None else [str(edge.id) for edge in block.incoming_edges]

    # ----------------------------------------------------------------------------------------------------------------
    def ego_blocks(self, pose: np.ndarray) -> List[str]:
        """Ids of the roadblocks / connectors ego is in (step 2 of the module docstring), nearest first."""
        config = self.config
        x, y, heading = (float(v) for v in pose[:3])
        point = Point2D(x, y)
        proximal = self.map_api.get_proximal_map_objects(point, config.search_radius_m, list(_BLOCK_LAYERS))
        candidates: List[Tuple[float, Any]] = []
        for layer in _BLOCK_LAYERS:
            for block in proximal.get(layer, []):
                distance = self._polygon_distance(block, x, y)
                if distance <= config.search_radius_m:
                    self._remember(block, layer)
                    candidates.append((distance, block))
        if not candidates:
            for layer in _BLOCK_LAYERS:
                try:
                    nearest_id, distance = self.map_api.get_distance_to_nearest_map_object(point, layer)
                except (ValueError, KeyError, AssertionError, IndexError):
                    continue
                if nearest_id is None:
                    continue
                block = self.block(str(nearest_id))
                if block is not None:
                    candidates.append((float(distance if distance is not None else math.inf), block))
        candidates.sort(key=lambda item: item[0])
        here = np.array([x, y])
        result = []
        for _, block in candidates:
            for lane in block.interior_edges:
                points = np.array([[state.x, state.y] for state in lane.baseline_path.discrete_path])
                if len(points) < 2:
                    continue
                displacement, tangent = _nearest_on_polyline(points, here)
                error = abs(float(wrap_angle(heading - tangent)))
                if displacement < config.max_displacement_m and error < config.max_heading_error_rad:
                    result.append(str(block.id))
                    break
        return list(dict.fromkeys(result))

    def _remember(self, block: Any, layer: SemanticMapLayer) -> None:
        block_id = str(block.id)
        if self._blocks.get(block_id) is None:
            self._blocks[block_id] = block
            self._layers[block_id] = layer

    @staticmethod
    def _polygon_distance(block: Any, x: float, y: float) -> float:
        try:
            return float(block.polygon.distance(Point(x, y)))
        except Exception:  # a block without a usable polygon: keep it as a candidate
            return 0.0

    # ----------------------------------------------------------------------------------------------------------------
    def correct(self, route_ids: Sequence[str], pose: np.ndarray) -> List[str]:
        """The repaired route (module docstring) for ego at rear-axle ``pose`` (x [m], y [m], heading [rad])."""
        config = self.config
        route = [block_id for block_id in dict.fromkeys(str(i) for i in route_ids) if block_id]
        unknown = [block_id for block_id in route if self.block(block_id) is None]
        if unknown:
            LOG.debug("route correction: dropping %d ids unknown to the map: %s", len(unknown), unknown[:5])
            route = [block_id for block_id in route if block_id not in unknown]
        if not route:
            return route
        starts = self.ego_blocks(pose)
        if starts and not set(starts) & set(route):
            backward = bfs_path(route[0], set(starts), self._incoming, config.backward_depth)
            if backward is not None:
                route = backward[::-1][:-1] + route
            else:
                heads = route[:3]
                best: Optional[List[str]] = None
                for start in starts:
                    path = bfs_path(start, set(heads), self._outgoing, config.forward_depth)
                    if path is not None and (best is None or len(path) < len(best)):
                        best = path
                if best is not None:
                    route = best + route[heads.index(best[-1]) + 1 :]
        route = self._fill_gaps(route)
        route = self._cut_loops(route)
        return list(dict.fromkeys(route))

    def _fill_gaps(self, route: List[str]) -> List[str]:
        filled = [route[0]]
        for nxt in route[1:]:
            previous = filled[-1]
            if previous not in self._incoming(nxt) and nxt not in self._outgoing(previous):
                path = bfs_path(previous, {nxt}, self._outgoing, self.config.gap_depth)
                if path is not None and len(path) >= 3:
                    filled.extend(block_id for block_id in path[1:-1] if block_id not in filled)
            filled.append(nxt)
        return filled

    def _cut_loops(self, route: List[str]) -> List[str]:
        seen: List[Tuple[str, Any]] = []
        for index, block_id in enumerate(route):
            if not self.is_connector(block_id):
                continue
            polygon = getattr(self.block(block_id), "polygon", None)
            if polygon is None:
                continue
            for earlier_id, earlier in seen:
                if earlier_id != block_id and polygon.intersection(earlier).area > self.config.loop_overlap_m2:
                    LOG.debug("route correction: loop at %s (overlaps %s); route cut there", block_id, earlier_id)
                    return route[:index]
            seen.append((block_id, polygon))
        return route
