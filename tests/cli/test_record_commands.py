"""``flowdrive simulate --record``, ``flowdrive render --record`` and ``flowdrive video``, through their parsers."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from flowdrive_planner.cli import render, simulate, video
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.record import read_record, record_from_result, record_path, write_record
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def _run(argv: list) -> int:
    parser = argparse.ArgumentParser(prog="flowdrive")
    subparsers = parser.add_subparsers(dest="command")
    for register in (simulate.register, render.register, video.register):
        register(subparsers)
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_simulate_records_and_video_has_steps_over_stride_frames(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    argv = ["simulate", "--planner", "constant_velocity", "--types", "stopping_with_lead", "--per-type", "1"]
    assert _run([*argv, "--no-progress", "--record", str(runs)]) == 0
    (path,) = runs.glob("*.npz")
    record = read_record(path)
    assert record.steps == 150 and record.planner == "constant_velocity" and record.score is not None
    assert _run(["render", "--record", str(runs), "--time", "14.9", "--output", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    gif = tmp_path / "run.gif"
    argv = ["video", "--record", str(runs), "--token", path.stem, "--output", str(gif), "--stride", "50"]
    assert _run([*argv, "--dpi", "20", "--no-progress"]) == 0
    with Image.open(gif) as image:
        assert image.n_frames == 150 // 50
    with pytest.raises(ValueError, match=r"expected a recorded time in \[0.0, 14.9\] s, got 15.0"):
        _run(["render", "--record", str(runs), "--time", "15.0"])
    with pytest.raises(ValueError, match="--record or --planner, not both"):
        _run(["render", "--record", str(runs), "--planner", "expert"])
    with pytest.raises(ValueError, match="--token needs --record"):
        _run(["render", "--token", path.stem])


def test_a_recorded_flowdrive_star_frame_renders_with_scored_candidates(reference_dir: Path, tmp_path: Path) -> None:
    scenario = generate_scenario(2, "following_lane_with_lead")
    options = {"checkpoint": str(reference_dir / "official_checkpoint_seed0.pth"), "checkpoint_format": "official"}
    planner = make_planner("flowdrive_star", scenario, options)
    result = run_scenario(scenario, planner, SimulationConfig(steps=2, record_plans=True))
    write_record(record_path(tmp_path, scenario.token), record_from_result(result, scenario))
    record = read_record(record_path(tmp_path, scenario.token))
    assert record.candidates is not None and record.candidate_scores is not None
    # the default (hybrid) step: 30 samples + 6 route copies + 5 IDM proposals
    assert record.candidate_scores.shape == record.candidates.shape[:2] == (2, 30 + 6 + 5)
    assert np.all((record.candidate_scores >= 0.0) & (record.candidate_scores <= 1.0))
    png = tmp_path / "star.png"
    argv = ["render", "--record", str(tmp_path), "--token", scenario.token, "--time", "0.1", "--output", str(png)]
    assert _run(argv) == 0 and png.stat().st_size > 10_000
    gif = tmp_path / "star.gif"
    assert _run(["video", "--record", str(tmp_path), "--output", str(gif), "--dpi", "20", "--no-progress"]) == 0
    with Image.open(gif) as image:
        assert image.n_frames == 2
