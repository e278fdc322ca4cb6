"""Dataset export: shards, index, byte-identical output, the expert future and features round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flowdrive_planner.features.build import build_features
from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.world.synthetic.export import (
    ExportConfig,
    export_dataset,
    load_shard,
    planning_instants,
    read_index,
    sample_features,
)
from flowdrive_planner.world.synthetic.map_styles import draw_map_style
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def test_export_is_byte_identical_and_complete(tmp_path: Path) -> None:
    config = ExportConfig(num_scenarios=2, first_seed=5, scenarios_per_shard=1, instant_stride_s=5.0)
    first = export_dataset(tmp_path / "a", config, progress=False)
    export_dataset(tmp_path / "b", config, progress=False)
    for name in ("index.json", "shard_00000.npz", "shard_00001.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    index = read_index(first)
    assert index["num_samples"] == 6 and index["num_scenarios"] == 2  # instants at 0, 5 and 10 s
    shard = load_shard(tmp_path / "a" / "shard_00001.npz")
    assert shard["ego_agent_future"].shape == (3, 40, 3) and shard["ego_agent_future"].dtype == np.float32
    assert shard["lanes"].dtype == np.float32 and shard["lanes"].shape == (3, 70, 20, 12)
    scenario = generate_scenario(6)
    assert shard["scenario_type"].tolist() == [scenario.scenario_type] * 3
    frame = int(shard["frame"][1])
    assert frame == planning_instants(scenario, config)[1]
    # The future is the logged ego in the frame of the instant.
    future = local_to_global_poses(shard["ego_agent_future"][1].astype(np.float64), scenario.ego[frame, :3])
    assert np.allclose(future[:, :2], scenario.ego[frame + 1 : frame + 41, :2], atol=1e-3)
    # Features are those of the one feature path.
    features = sample_features(shard, 1)
    reference = build_features(scenario.scene_at(frame))
    assert np.allclose(features.lanes.numpy(), reference.lanes.numpy(), atol=1e-5)
    assert features.lanes_is_route.dtype == reference.lanes_is_route.dtype


def test_bad_export_config_raises() -> None:
    with pytest.raises(ValueError, match="num_scenarios"):
        ExportConfig(num_scenarios=0)
    with pytest.raises(ValueError, match="last_instant_s"):
        ExportConfig(num_scenarios=1, last_instant_s=12.0)
    with pytest.raises(ValueError, match=r"ExportConfig\.backend"):
        ExportConfig(num_scenarios=1, backend="dask")  # type: ignore[arg-type]


def test_export_refuses_a_folder_that_is_not_empty_unless_overwrite(tmp_path: Path) -> None:
    two = ExportConfig(num_scenarios=2, scenarios_per_shard=1, instant_stride_s=5.0)
    export_dataset(tmp_path, two, progress=False)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    one = ExportConfig(num_scenarios=1, first_seed=7, instant_stride_s=5.0)
    with pytest.raises(FileExistsError, match=r"is not empty \(index.json, shard_00000.npz, shard_00001.npz\)"):
        export_dataset(tmp_path, one, progress=False)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # untouched
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / ".shard_00000.npz.0123abcd.tmp").write_bytes(b"left by a killed export")
    export_dataset(tmp_path, one, progress=False, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json", "notes.txt", "shard_00000.npz"]
    index = read_index(tmp_path)
    assert index["num_scenarios"] == 1 and index["first_seed"] == 7 and len(index["shards"]) == 1  # type: ignore[arg-type]
    assert load_shard(tmp_path / "shard_00000.npz")["token"].tolist() == [generate_scenario(7).token] * 3


def test_export_draws_each_seeds_map_style_and_refuses_the_held_out_one(tmp_path: Path) -> None:
    styles = ("standard", "wide")
    config = ExportConfig(num_scenarios=2, first_seed=10, instant_stride_s=11.0, map_styles=styles)
    index = read_index(export_dataset(tmp_path, config, progress=False))
    assert index["map_styles"] == ["standard", "wide"]
    tokens = load_shard(tmp_path / "shard_00000.npz")["token"].tolist()
    drawn = [draw_map_style(seed, styles) for seed in (10, 11)]
    assert drawn == ["wide", "standard"] and tokens == ["syn_wide_0000000010"] * 2 + ["syn_0000000011"] * 2
    assert generate_scenario(10, None, "wide").token == tokens[0]
    assert ExportConfig(num_scenarios=1).map_styles == ("standard",)  # the default: the data as before styles
    with pytest.raises(ValueError, match=r"\['tight'\] is the held-out map style family"):
        ExportConfig(num_scenarios=1, map_styles=("standard", "tight"))
    assert ExportConfig(num_scenarios=1, map_styles=("tight",), allow_held_out=True).map_styles == ("tight",)
    with pytest.raises(ValueError, match="map_style: expected one of"):
        ExportConfig(num_scenarios=1, map_styles=("curvy",))
