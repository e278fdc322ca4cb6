"""Frames of a recorded run (:mod:`~flowdrive_planner.world.simulation.record`): the scene of a step rebuilt from
the record and the regenerated scenario, drawn by :func:`~flowdrive_planner.world.render.draw_scene` with the
step's chosen plan, its candidates coloured by score, the route, the lights and the infractions so far (an ``X`` at
the ego rear axle at the infraction's time, with its kind and time), without simulating again."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, List, Optional, Union

import numpy as np
from matplotlib.figure import Figure

from flowdrive_planner.validation import check_int
from flowdrive_planner.world.render import Marker, draw_scene, figure_pixels
from flowdrive_planner.world.simulation.failures import COLLISION_KINDS, Infraction
from flowdrive_planner.world.simulation.record import RunRecord, read_record, record_path, replay_scene
from flowdrive_planner.world.synthetic.scenario import STEP_S, Scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

__all__ = [
    "draw_record_frame",
    "find_record",
    "frame_steps",
    "infraction_markers",
    "load_record",
    "record_frame_pixels",
    "record_scenario",
]


def find_record(directory: Union[str, Path], token: Optional[str] = None) -> Path:
    """The record of ``token`` in ``directory`` (``DIR/<token>.npz``); without a token the folder's only record.

    Raises:
        ValueError: no such record (the message lists the tokens there), or no token and several records.
    """
    folder = Path(directory)
    tokens = sorted(path.stem for path in folder.glob("*.npz"))
    if token is None:
        if len(tokens) != 1:
            raise ValueError(f"--token: {folder} holds {len(tokens)} records, name one of {tokens[:10]}")
        token = tokens[0]
    path = record_path(folder, token)
    if not path.is_file():
        raise ValueError(f"--token: no record {path}; records there: {tokens[:10]}")
    return path


def record_scenario(record: RunRecord) -> Scenario:
    """The recorded scenario, regenerated from its seed, type and map style."""
    return generate_scenario(record.seed, record.scenario_type, record.map_style)


def infraction_markers(record: RunRecord, step: int) -> List[Marker]:
    """The infractions up to the time of ``step``: (x, y) of the ego rear axle at each one's time and its kind."""
    now = float(record.time_s[step])
    markers: List[Marker] = []
    for item in record.infractions:
        if item.time_s > now + 1e-9:
            continue
        frame = int(np.clip(round((item.time_s - float(record.time_s[0])) / STEP_S), 0, record.ego.shape[0] - 1))
        x, y = record.ego[frame, :2]
        markers.append((float(x), float(y), _infraction_text(item)))
    return markers


def _infraction_text(item: Infraction) -> str:
    """``"collision rear (vehicle) 5.1 s"``, ``"red_light 3.0 s"``."""
    kind = f"collision {item.kind}" if item.kind in COLLISION_KINDS else item.kind
    other = f" ({item.other_type})" if item.other_type and item.kind in COLLISION_KINDS else ""
    return f"{kind}{other} {item.time_s:.1f} s"


def frame_steps(record: RunRecord, stride: int = 1) -> List[int]:
    """The steps drawn as video frames: ``0, stride, 2 * stride, ...`` below the simulated steps (``ceil(S /
    stride)`` frames)."""
    check_int("stride", stride, minimum=1)
    return list(range(0, record.steps, stride))


def draw_record_frame(
    record: RunRecord, scenario: Scenario, step: int, radius: float = 50.0, legend: bool = True
) -> Figure:
    """The figure of ``step`` of ``record`` (``scenario``: :func:`record_scenario`)."""
    if not 0 <= step < record.steps:
        raise ValueError(f"draw_record_frame.step: expected 0 <= step < {record.steps}, got {step}")
    scene = replay_scene(record, scenario, step)
    candidates, scores = record.step_candidates(step)
    score = "" if record.score is None else f", score {record.score:.3f}"
    return draw_scene(
        scene,
        road_network=scenario.road_network,
        plan=record.plan(step),
        candidates=candidates,
        candidate_scores=scores,
        title=f"{record.scenario_type} seed {record.seed} ({record.planner}{score})",
        radius=radius,
        markers=infraction_markers(record, step),
        legend=legend,
    )


def record_frame_pixels(
    record: RunRecord, steps: List[int], radius: float = 50.0, dpi: int = 80
) -> Iterator[np.ndarray]:
    """``[H, W, 3]`` uint8 frames of ``steps`` (all of one size) at ``dpi`` (8 x 8 inch figures)."""
    scenario = record_scenario(record)
    for step in steps:
        figure = draw_record_frame(record, scenario, step, radius)
        figure.set_dpi(dpi)
        yield figure_pixels(figure)


def load_record(directory: Union[str, Path], token: Optional[str] = None) -> RunRecord:
    """:func:`read_record` of :func:`find_record`."""
    return read_record(find_record(directory, token))
