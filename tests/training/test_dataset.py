"""Training datasets: the sharded export (memory-mapped, lazy) and official per-scenario npz files."""

from __future__ import annotations

import json
import pickle
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.training.dataset import OfficialNpzDataset, ShardedDataset, collate_samples, open_dataset
from flowdrive_planner.training.npz import open_npz
from flowdrive_planner.world.synthetic.export import combine_exports, load_shard, sample_features
from tests.training.corruption import copy_dataset, flip_member_byte
from tests.training.helpers import write_official_npz


def test_sharded_export_reads_the_exported_samples(exported_dataset: Path) -> None:
    dataset = open_dataset(exported_dataset, max_open_shards=1)
    assert isinstance(dataset, ShardedDataset) and len(dataset) == 24
    shard = load_shard(exported_dataset / "shard_00001.npz")
    sample = dataset[15]  # shard 1, row 3
    assert dataset.locate(15) == (1, 3) and sample.index == 15
    expected = sample_features(shard, 3)
    for name, value in expected.as_dict().items():
        assert torch.equal(getattr(sample.features, name), value), name
    assert torch.equal(sample.future, torch.from_numpy(shard["ego_agent_future"][3]))
    assert sample.scenario_type == str(shard["scenario_type"][3])
    assert isinstance(dataset._open[1]["lanes"], np.memmap)  # memory-mapped, not loaded
    dataset[0]
    assert list(dataset._open) == [0]  # at most max_open_shards stay open
    assert len(pickle.loads(pickle.dumps(dataset))._open) == 0  # workers open their own maps
    futures = dataset.futures()
    assert futures.shape == (24, 40, 3) and np.array_equal(futures[12:], shard["ego_agent_future"])
    assert dataset.scenario_types()[12:] == [str(t) for t in shard["scenario_type"]]
    with pytest.raises(IndexError, match="out of range for 24 samples"):
        dataset[24]


def test_combined_exports_read_every_sources_shards_in_order(exported_dataset: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    index = json.loads((exported_dataset / "index.json").read_text())
    index["shards"] = index["shards"][1:]
    index["num_samples"], index["num_scenarios"] = 12, 1
    index["scenario_types"] = {str(load_shard(exported_dataset / "shard_00001.npz")["scenario_type"][0]): 12}
    (other / "index.json").write_text(json.dumps(index))
    (other / "shard_00001.npz").write_bytes((exported_dataset / "shard_00001.npz").read_bytes())
    combined = json.loads(combine_exports(tmp_path / "mix", [exported_dataset, other]).read_text())
    assert combined["num_samples"] == 36 and combined["num_scenarios"] == 3
    assert [s["file"] for s in combined["shards"]][-1] == "../other/shard_00001.npz"
    dataset, first = open_dataset(tmp_path / "mix"), open_dataset(exported_dataset)
    assert combined["scenario_types"] == dict(Counter(dataset.scenario_types()))
    assert len(dataset) == 36 and dataset.scenario_types() == first.scenario_types() + first.scenario_types()[12:]
    for mixed, source in ((5, 5), (20, 20), (30, 18)):
        assert torch.equal(dataset[mixed].future, first[source].future)
        assert torch.equal(dataset[mixed].features.lanes, first[source].features.lanes)
    index["feature_config"]["num_lanes"] = 10
    (other / "index.json").write_text(json.dumps(index))
    with pytest.raises(ValueError, match="feature_config"):
        combine_exports(tmp_path / "bad", [exported_dataset, other])


def test_collate_builds_a_training_batch(exported_dataset: Path) -> None:
    dataset = open_dataset(exported_dataset / "index.json")
    batch = collate_samples([dataset[i] for i in (0, 13, 5)])
    assert batch.batch_size == 3 and batch.features.batch_size == 3
    assert batch.future.shape == (3, 40, 3) and batch.indices.tolist() == [0, 13, 5]
    assert batch.features.lanes_has_speed_limit.dtype == torch.bool
    assert len(batch.scenario_types) == 3
    with pytest.raises(ValueError, match="at least one sample"):
        collate_samples([])


def test_official_npz_files_folder_and_json_list(tmp_path: Path) -> None:
    first = write_official_npz(tmp_path / "npz", 3)
    dataset = open_dataset(tmp_path / "npz")
    assert isinstance(dataset, OfficialNpzDataset) and len(dataset) == 3
    sample = dataset[0]
    expected = FlowDriveFeatures.from_official_dict(first)
    for name, value in expected.as_dict().items():
        assert torch.equal(getattr(sample.features, name), value), name
    np.testing.assert_array_equal(sample.future.numpy(), first["ego_agent_future"])
    assert sample.scenario_type == "straight" and dataset.scenario_types() == ["straight", "turn", "straight"]
    assert dataset.futures().shape == (3, 40, 3)
    listing = tmp_path / "npz" / "scenarios_training.json"
    listing.write_text(json.dumps(["scene_2.npz", "scene_1.npz"]))
    listed = open_dataset(listing)
    assert len(listed) == 2 and listed.scenario_types() == ["straight", "turn"]


def test_open_npz_maps_stored_members_and_reads_compressed_ones(tmp_path: Path) -> None:
    arrays = {"a": np.arange(12, dtype=np.float32).reshape(3, 4), "b": np.array("text"), "c": np.zeros((0, 2))}
    np.savez(tmp_path / "stored.npz", **arrays)
    np.savez_compressed(tmp_path / "compressed.npz", **arrays)
    for name, mapped in (("stored.npz", True), ("compressed.npz", False)):
        loaded = open_npz(tmp_path / name)
        assert isinstance(loaded["a"], np.memmap) == mapped
        for key, value in arrays.items():
            np.testing.assert_array_equal(loaded[key], value)
    np.savez(tmp_path / "objects.npz", o=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ValueError, match="object arrays"):
        open_npz(tmp_path / "objects.npz")


def test_bad_paths_raise_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="is not an export folder"):
        open_dataset(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"neither index\.json nor \.npz files"):
        open_dataset(tmp_path / "empty")
    (tmp_path / "index.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="expected format 'flowdrive-synthetic-v1'"):
        open_dataset(tmp_path / "index.json")


def test_a_corrupted_shard_is_refused_naming_it_before_its_samples_are_used(
    exported_dataset: Path, tmp_path: Path
) -> None:
    folder = copy_dataset(exported_dataset, tmp_path / "data")
    flip_member_byte(folder / "shard_00001.npz", "lanes")
    dataset = ShardedDataset(folder)
    first_of_shard_1 = dataset.offsets[1]
    assert dataset.sample_source(first_of_shard_1 + 2) == "shard_00001.npz[2]"
    dataset[0]  # shard 0 is intact
    with pytest.raises(ValueError, match=r"shard_00001\.npz\[lanes\]: corrupt member.*Bad CRC-32"):
        dataset[first_of_shard_1]
    assert np.isfinite(dataset.futures()).all()  # the futures member is intact and checked on its own
    flip_member_byte(folder / "shard_00000.npz", "ego_agent_future", offset=200)
    with pytest.raises(ValueError, match=r"shard_00000\.npz\[ego_agent_future\]: corrupt member"):
        dataset.futures()


def test_open_npz_verify_checks_only_the_named_members(tmp_path: Path) -> None:
    path = tmp_path / "stored.npz"
    np.savez(path, a=np.arange(1000, dtype=np.float64), b=np.ones(1000))
    flip_member_byte(path, "a")
    assert open_npz(path)["a"].shape == (1000,)  # a memory map does not check
    open_npz(path, verify=("b",))
    for verify in (True, ("a",)):
        with pytest.raises(ValueError, match=r"stored\.npz\[a\]: corrupt member"):
            open_npz(path, verify=verify)
    with pytest.raises(ValueError, match=r"stored\.npz\[a\]: corrupt member"):
        open_npz(path, mmap=False)  # a normal read always checks


def test_a_corrupted_official_file_is_a_value_error_naming_it(tmp_path: Path) -> None:
    write_official_npz(tmp_path / "npz", 2)
    flip_member_byte(tmp_path / "npz" / "scene_1.npz", "lanes")
    dataset = open_dataset(tmp_path / "npz")
    dataset[0]
    assert dataset.sample_source(1) == str(tmp_path / "npz" / "scene_1.npz")
    with pytest.raises(ValueError, match=r"scene_1\.npz: corrupt file \(Bad CRC-32"):
        dataset[1]
