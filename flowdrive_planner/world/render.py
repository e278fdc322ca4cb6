"""Top-down picture of a scene: drivable area, route, lanes, crosswalks, traffic lights, agents, ego, the chosen
plan and the candidates (coloured by score, with a colour bar), infraction markers, a legend and a scale bar.

Uses matplotlib's object API (``Figure`` + Agg canvas), never ``pyplot``, so it has no global state and works
without a display. Coordinates are global; the view is centred on the ego rear axle. :func:`draw_scene` builds the
figure, :func:`render_scene` writes it as a PNG and :func:`figure_pixels` gives its RGB pixels (video frames).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.patches import Polygon as PolygonPatch
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
from shapely.geometry import MultiPolygon, Polygon

from flowdrive_planner.boxes import box_corners
from flowdrive_planner.scene import AgentType, Scene, TrafficLightStatus, VehicleParameters

__all__ = ["Marker", "draw_scene", "figure_pixels", "render_scene"]

Marker = Tuple[float, float, str]
"""An annotated point of the picture: (x [m], y [m], text), e.g. where an infraction happened and its kind."""

_LIGHT_COLORS = {
    TrafficLightStatus.GREEN: "#2ca02c",
    TrafficLightStatus.YELLOW: "#ffbf00",
    TrafficLightStatus.RED: "#d62728",
}
_AGENT_COLORS = {AgentType.VEHICLE: "#1f77b4", AgentType.PEDESTRIAN: "#ff7f0e", AgentType.BICYCLE: "#17becf"}
_EGO_COLOR = "#e377c2"
_PLAN_COLOR = "#e6007e"  # apart from viridis (the candidates by score)
_CANDIDATE_COLOR = "#9400d3"
_UNSCORED_COLOR = "#7f7f7f"
_ROUTE_COLOR = "#d9ecd0"
_MARKER_COLOR = "#000000"
_SCORE_MAP = "viridis"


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


def _scale_bar_length(radius: float) -> float:
    """A round bar length [m] near a fifth of the view's half width."""
    for length in (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0):
        if length >= radius / 5.0:
            return length
    return 1000.0


def _draw_candidates(figure: Figure, ax: Any, candidates: np.ndarray, scores: Optional[np.ndarray]) -> List[Any]:
    """Candidate lines, coloured by score (viridis over [0, 1], best on top) with a colour bar when scored, grey
    where a score is missing; returns the legend handles."""
    lines = list(np.asarray(candidates, dtype=np.float64)[..., :2])
    if scores is None:
        ax.add_collection(LineCollection(lines, colors=_CANDIDATE_COLOR, linewidths=0.7, alpha=0.3, zorder=7))
        return [Line2D([], [], color=_CANDIDATE_COLOR, alpha=0.5, linewidth=1.0, label="candidates")]
    values = np.asarray(scores, dtype=np.float64)
    norm = Normalize(0.0, 1.0)
    cmap = colormaps[_SCORE_MAP]
    scored = np.isfinite(values)
    if (~scored).any():
        grey = [lines[i] for i in np.flatnonzero(~scored)]
        ax.add_collection(LineCollection(grey, colors=_UNSCORED_COLOR, linewidths=0.7, alpha=0.4, zorder=7))
    order = np.flatnonzero(scored)[np.argsort(values[scored], kind="stable")]  # the best drawn last
    if len(order):
        colors = cmap(norm(values[order]))
        ax.add_collection(
            LineCollection([lines[i] for i in order], colors=colors, linewidths=1.0, alpha=0.85, zorder=7)
        )
    bar = figure.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("candidate score")
    return [Line2D([], [], color=cmap(0.8), linewidth=1.0, label="candidates (by score)")]


def _legend_handles(scene: Scene, has_route: bool, has_plan: bool, markers: Sequence[Marker]) -> List[Any]:
    handles: List[Any] = [Patch(facecolor=_EGO_COLOR, edgecolor="black", label="ego")]
    present = {AgentType(int(t)) for t, v in zip(scene.agents.types, scene.agents.valid) if v[-1]}
    handles += [
        Patch(facecolor=_AGENT_COLORS[kind], edgecolor="black", label=kind.name.lower())
        for kind in (AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE)
        if kind in present
    ]
    if len(scene.static_objects):
        handles.append(Patch(facecolor="#7f7f7f", edgecolor="black", label="static object"))
    if has_route:
        handles.append(Patch(facecolor=_ROUTE_COLOR, edgecolor="none", label="route"))
    if has_plan:
        handles.append(Line2D([], [], color=_PLAN_COLOR, linewidth=2.2, label="chosen plan"))
    states = {scene.traffic_lights.status_of(lane.id) for lane in scene.map.lanes}
    handles += [
        Line2D([], [], color=color, linewidth=4, label=f"{status.name.lower()} light")
        for status, color in _LIGHT_COLORS.items()
        if status in states
    ]
    if markers:
        handles.append(Line2D([], [], color=_MARKER_COLOR, marker="X", linestyle="none", label="infraction"))
    return handles


def draw_scene(
    scene: Scene,
    road_network: Optional[object] = None,
    plan: Optional[np.ndarray] = None,
    candidates: Optional[np.ndarray] = None,
    route_lane_ids: Sequence[str] = (),
    title: str = "",
    radius: float = 60.0,
    candidate_scores: Optional[np.ndarray] = None,
    markers: Sequence[Marker] = (),
    legend: bool = True,
    scale_bar: bool = True,
) -> Figure:
    """The top-down figure of ``scene`` (an 8 x 8 inch ``Figure`` on an Agg canvas).

    Args:
        scene: the scene (global frame); ego and agent histories are drawn as fading trails.
        road_network: optional :class:`~flowdrive_planner.world.synthetic.road_network.RoadNetwork` for crosswalks and
            pick-up/drop-off areas (anything with ``crosswalks`` / ``pickup_dropoff`` attributes).
        plan: optional ``[T, 3]`` global rear-axle poses of the chosen plan.
        candidates: optional ``[K, T, 3]`` global poses of candidate trajectories (NaN rows are gaps).
        route_lane_ids: lanes to highlight as the route (default: the lanes of the scene's route roadblocks).
        title: figure title.
        radius: half width of the view around the ego [m].
        candidate_scores: optional ``[K]`` scores of ``candidates`` in [0, 1] (NaN: unscored, grey): candidates are
            coloured by score (viridis over [0, 1]) with a colour bar.
        markers: annotated points (an ``X`` and the text), e.g. infractions.
        legend: draw the legend.
        scale_bar: draw a scale bar (lower left).
    """
    figure = Figure(figsize=(8, 8), layout="constrained")  # no empty margins in fixed-size video frames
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
    route_polygons = [lane.polygon for lane in lanes if lane.id in route]
    _fill(ax, route_polygons, facecolor=_ROUTE_COLOR, edgecolor="none", zorder=2)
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

    handles: List[Any] = []
    if candidates is not None and len(candidates):
        handles = _draw_candidates(figure, ax, candidates, candidate_scores)
    if plan is not None and len(plan):
        plan = np.asarray(plan)
        ax.plot(plan[:, 0], plan[:, 1], color="white", linewidth=4.0, zorder=8)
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

    for x, y, text in markers:
        ax.scatter([x], [y], s=90, marker="X", color=_MARKER_COLOR, edgecolors="white", linewidths=0.8, zorder=10)
        ax.annotate(
            text,
            (x, y),
            xytext=(6, 6),
            textcoords="offset points",
            fontsize=8,
            color=_MARKER_COLOR,
            bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
            zorder=10,
        )

    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if scale_bar:
        length = _scale_bar_length(radius)
        ax.add_artist(
            AnchoredSizeBar(
                ax.transData, length, f"{length:g} m", "lower left", pad=0.4, frameon=True, size_vertical=0.4
            )
        )
    if legend:
        handles = _legend_handles(scene, bool(route_polygons), plan is not None and len(plan) > 0, markers) + handles
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85)
    speed = scene.ego.speed
    ax.set_title(f"{title}  t={scene.ego.time_s[-1]:.1f} s  v={speed:.1f} m/s".strip(), fontsize=10)
    return figure


def figure_pixels(figure: Figure) -> np.ndarray:
    """``[H, W, 3]`` uint8 RGB pixels of ``figure`` (its full canvas: the same size for every figure of one size)."""
    canvas = figure.canvas
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]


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
    candidate_scores: Optional[np.ndarray] = None,
    markers: Sequence[Marker] = (),
) -> Path:
    """Write the top-down PNG of :func:`draw_scene` to ``output`` (parent folders are created) at ``dpi`` and
    return its path; the other arguments are :func:`draw_scene`'s."""
    figure = draw_scene(
        scene,
        road_network=road_network,
        plan=plan,
        candidates=candidates,
        route_lane_ids=route_lane_ids,
        title=title,
        radius=radius,
        candidate_scores=candidate_scores,
        markers=markers,
    )
    path = Path(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
