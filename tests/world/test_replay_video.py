"""Frames of recorded runs and the animation writer: frame steps, infraction markers, GIF frame counts, refusals."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from flowdrive_planner.world.replay import (
    draw_record_frame,
    find_record,
    frame_steps,
    infraction_markers,
    record_frame_pixels,
    record_scenario,
)
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.failures import Infraction
from flowdrive_planner.world.simulation.record import RunRecord, record_from_result, record_path, write_record
from flowdrive_planner.world.synthetic.scenarios import generate_scenario
from flowdrive_planner.world.video import write_animation

INFRACTIONS = (Infraction("rear", 0.1, 4.0, "a", "vehicle"), Infraction("over_speed", 0.3, 9.0))


@pytest.fixture(scope="module")
def record() -> RunRecord:
    scenario = generate_scenario(2, "following_lane_with_lead")
    result = run_scenario(scenario, make_planner("pdm_closed", scenario), SimulationConfig(steps=5, record_plans=True))
    return record_from_result(result, scenario, INFRACTIONS, 0.5)


def test_frame_steps_and_markers(record: RunRecord) -> None:
    assert frame_steps(record) == [0, 1, 2, 3, 4]
    assert frame_steps(record, 2) == [0, 2, 4] and frame_steps(record, 5) == [0] and frame_steps(record, 9) == [0]
    with pytest.raises(ValueError, match="stride"):
        frame_steps(record, 0)
    assert infraction_markers(record, 0) == []
    ((x, y, text),) = infraction_markers(record, 2)  # the rear collision at 0.1 s: ego rear axle at frame 1
    assert (x, y) == (record.ego[1, 0], record.ego[1, 1]) and text == "collision rear (vehicle) 0.1 s"
    assert [m[2] for m in infraction_markers(record, 4)] == ["collision rear (vehicle) 0.1 s", "over_speed 0.3 s"]


def test_a_frame_draws_scored_candidates_with_a_colour_bar(record: RunRecord) -> None:
    figure = draw_record_frame(record, record_scenario(record), 3)
    axes = figure.get_axes()
    assert len(axes) == 2 and axes[1].get_ylabel() == "candidate score"  # the map and the colour bar
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert {"ego", "chosen plan", "route", "candidates (by score)", "infraction"} <= set(labels)
    with pytest.raises(ValueError, match="0 <= step < 5"):
        draw_record_frame(record, record_scenario(record), 5)


def test_a_gif_has_one_frame_per_stride(record: RunRecord, tmp_path: Path) -> None:
    for stride, count in ((1, 5), (2, 3)):
        frames = record_frame_pixels(record, frame_steps(record, stride), dpi=30)
        path = tmp_path / f"run_{stride}.gif"
        assert write_animation(path, frames, fps=5) == count
        with Image.open(path) as gif:
            assert gif.n_frames == count and gif.size == (240, 240)


def test_animation_refusals(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    frame = np.zeros((4, 4, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match=r"one of \['.gif', '.mp4'\], got 'x.avi'"):
        write_animation(tmp_path / "x.avi", [frame])
    with pytest.raises(ValueError, match="no frames"):
        write_animation(tmp_path / "x.gif", [])
    with pytest.raises(ValueError, match="frame 1 is"):
        write_animation(tmp_path / "x.gif", [frame, np.zeros((5, 4, 3), dtype=np.uint8)])
    with pytest.raises(ValueError, match=r"expected \[H, W, 3\] uint8"):
        write_animation(tmp_path / "x.gif", [frame.astype(np.float32)])
    monkeypatch.setitem(sys.modules, "imageio", None)  # `import imageio` fails, installed or not
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(ImportError, match=r"flowdrive-planner\[viz\]"):
        write_animation(tmp_path / "x.mp4", [frame])


def test_find_record(record: RunRecord, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="holds 0 records"):
        find_record(tmp_path)
    path = write_record(record_path(tmp_path, record.token), record)
    assert find_record(tmp_path) == path == find_record(tmp_path, record.token)
    with pytest.raises(ValueError, match=f"no record .*syn_9.npz; records there: \\['{record.token}'\\]"):
        find_record(tmp_path, "syn_9")


def test_an_mp4_where_imageio_and_its_ffmpeg_exist(record: RunRecord, tmp_path: Path) -> None:
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    path = tmp_path / "run.mp4"
    assert write_animation(path, record_frame_pixels(record, frame_steps(record, 2), dpi=30), fps=5) == 3
    with imageio.get_reader(str(path)) as reader:
        assert reader.count_frames() == 3
