"""Top-down PNG of a scene: drivable area, lanes, crosswalks, traffic lights, agents, ego, plan and candidates.

Uses matplotlib's object API (``Figure`` + Agg canvas), never ``pyplot``, so it has no global state and works
without a display. Coordinates are global; the view is centred on the ego rear axle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as PolygonPatch
from shapely.geometry import MultiPolygon, Polygon

from flowdrive_planner.boxes import box_corners
from flowdrive_planner.scene import AgentType, Scene, TrafficLightStatus, VehicleParameters

__all__ = ["render_scene"]

_LIGHT_COLORS = {
    TrafficLightStatus.GREEN: "#2ca02c",
    TrafficLightStatus.YELLOW: "#ffbf00",
    TrafficLightStatus.RED: "#d62728",
}
_AGENT_COLORS = {AgentType.VEHICLE: "#1f77b4", AgentType.PEDESTRIAN: "#ff7f0e", AgentType.BICYCLE: "#17becf"}
_EGO_COLOR = "#e377c2"
_PLAN_COLOR = "#9400d3"


def _polygon_parts(geometry: object) -> Sequence[Polygon]:
    if isinstance(geometry, Polygon):
        return [geometry]
    if isinstance(geometry, MultiPolygon):
        return list(geometry.geoms)
    return []


def _fill(ax: Any, geometries: Sequence[object], **style: Any) -> None:
    patches = [PolygonPatch(np.asarray(p.exterior.coords), closed=True) for g in geometries for p in _polygon_parts(g)]
    if patches:
        ax.add_collection(PatchCollection(patches, **style))


def render_scene(
    output: Union[str, Path],
    scene: Scene,
    road_network: Optional[object] = None,
    plan: Optional[np.ndarray] = None,
    candidates: Optional[np.ndarray] = None,
    route_lane_ids: Sequence[str] = (),
    title: str = "",
    radius: float = 60.0,
    dpi: int = 110,
) -> Path:
    """Write a top-down PNG of ``scene`` to ``output`` and return its path.

    Args:
        output: PNG path (parent folders are created).
        scene: the scene (global frame); ego and agent histories are drawn as fading trails.
        road_network: optional :class:`~flowdrive_planner.world.synthetic.road_network.RoadNetwork` for crosswalks and
            pick-up/drop-off areas (anything with ``crosswalks`` / ``pickup_dropoff`` attributes).
        plan: optional ``[T, 3]`` global rear-axle poses of the selected plan.
        candidates: optional ``[K, T, 3]`` global poses of candidate trajectories.
        route_lane_ids: lanes to highlight as the route.
        title: figure title.
        radius: half width of the view around the ego [m].
        dpi: resolution.
    """
    figure = Figure(figsize=(8, 8))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 1, 1)
    ax.set_facecolor("#f4f1ea")
    ego = scene.ego.pose
    view = np.array([ego[0] - radius, ego[0] + radius, ego[1] - radius, ego[1] + radius])

    lanes = scene.map.lanes
    _fill(ax, scene.map.drivable_area, facecolor="#c8c8c8", edgecolor="none", zorder=1)
    if road_network is not None:
        _fill(ax, getattr(road_network, "pickup_dropoff", ()), facecolor="#b7d3ea", edgecolor="#6b9ac4", zorder=1.5)
    route = set(route_lane_ids) | {
        lane.id for lane in lanes if lane.roadblock_id in set(scene.route_roadblock_ids) and not route_lane_ids
    }
    _fill(ax, [lane.polygon for lane in lanes if lane.id in route], facecolor="#d9ecd0", edgecolor="none", zorder=2)
    boundaries = [b for lane in lanes if not lane.is_connector for b in (lane.left_boundary, lane.right_boundary)]
    ax.add_collection(LineCollection(boundaries, colors="white", linewidths=1.0, zorder=3))
    centrelines = [lane.centerline for lane in lanes]
    ax.add_collection(LineCollection(centrelines, colors="#8c8c8c", linewidths=0.5, linestyles="--", zorder=3))
    if road_network is not None:
        _fill(
            ax,
            getattr(road_network, "crosswalks", ()),
            facecolor="white",
            edgecolor="#555555",
            hatch="||",
            alpha=0.8,
            zorder=3.5,
        )

    for lane in lanes:
        status = scene.traffic_lights.status_of(lane.id)
        if status in _LIGHT_COLORS:
            line = lane.centerline[: max(2, min(4, lane.centerline.shape[0]))]
            ax.plot(line[:, 0], line[:, 1], color=_LIGHT_COLORS[status], linewidth=4, solid_capstyle="butt", zorder=4)

    statics = scene.static_objects
    if len(statics):
        corners = box_corners(statics.poses[:, :2], statics.poses[:, 2], statics.sizes)
        _fill(ax, [Polygon(c) for c in corners], facecolor="#7f7f7f", edgecolor="black", linewidth=0.5, zorder=5)

    agents = scene.agents
    for row in range(len(agents)):
        valid = agents.valid[row]
        if not valid[-1]:
            continue
        kind = AgentType(int(agents.types[row]))
        color = _AGENT_COLORS[kind]
        trail = agents.poses[row, valid, :2]
        ax.plot(trail[:, 0], trail[:, 1], color=color, alpha=0.35, linewidth=1.0, zorder=5)
        corners = box_corners(agents.poses[row, -1:, :2], agents.poses[row, -1:, 2], agents.sizes[row, -1:])[0]
        ax.add_patch(PolygonPatch(corners, closed=True, facecolor=color, edgecolor="black", linewidth=0.6, zorder=6))
        front = corners[[0, 3]].mean(axis=0)
        ax.plot(
            [agents.poses[row, -1, 0], front[0]],
            [agents.poses[row, -1, 1], front[1]],
            color="white",
            linewidth=0.8,
            zorder=6.5,
        )

    if candidates is not None and len(candidates):
        ax.add_collection(
            LineCollection(
                list(np.asarray(candidates)[..., :2]), colors=_PLAN_COLOR, linewidths=0.7, alpha=0.3, zorder=7
            )
        )
    if plan is not None and len(plan):
        plan = np.asarray(plan)
        ax.plot(plan[:, 0], plan[:, 1], color=_PLAN_COLOR, linewidth=2.2, zorder=8)
        ax.scatter(plan[::10, 0], plan[::10, 1], s=10, color=_PLAN_COLOR, zorder=8)

    vehicle: VehicleParameters = scene.ego.vehicle
    history = scene.ego.rear_axle
    ax.plot(history[:, 0], history[:, 1], color=_EGO_COLOR, alpha=0.5, linewidth=1.5, zorder=8)
    center = ego[:2] + vehicle.rear_axle_to_center * np.array([np.cos(ego[2]), np.sin(ego[2])])
    corners = box_corners(center[None], ego[2:3], np.array([[vehicle.width, vehicle.length]]))[0]
    ax.add_patch(PolygonPatch(corners, closed=True, facecolor=_EGO_COLOR, edgecolor="black", linewidth=1.0, zorder=9))
    front = corners[[0, 3]].mean(axis=0)
    ax.plot([center[0], front[0]], [center[1], front[1]], color="white", linewidth=1.2, zorder=9.5)

    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    speed = scene.ego.speed
    ax.set_title(f"{title}  t={scene.ego.time_s[-1]:.1f} s  v={speed:.1f} m/s".strip(), fontsize=10)
    path = Path(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
