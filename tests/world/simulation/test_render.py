"""The top-down PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flowdrive_planner.world.render import render_scene
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def test_render_writes_a_png(tmp_path: Path) -> None:
    scenario = generate_scenario(1, "starting_left_turn")
    index = scenario.start_index + 30
    plan = scenario.ego[index : index + 41, :3]
    candidates = np.stack([plan + np.array([0.0, offset, 0.0]) for offset in (-1.0, 1.0)])
    path = render_scene(
        tmp_path / "sub" / "scene.png",
        scenario.scene_at(index),
        road_network=scenario.road_network,
        plan=plan,
        candidates=candidates,
        title="test",
    )
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
