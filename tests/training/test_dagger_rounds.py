"""DAgger rounds: training seeds only, a tiny round end to end (data in the export format, a loadable fine-tuned
model), and resumable stages (finished stages and shards are not redone; a folder keeps its settings)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import torch

from flowdrive_planner.cli import SUBCOMMANDS, main
from flowdrive_planner.model.checkpoint import load_checkpoint, save_checkpoint
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.training.config import load_training_config
from flowdrive_planner.training.dagger import rollout as rollout_module
from flowdrive_planner.training.dagger.rollout import RolloutConfig, learner_score, record_iterations, scores_path
from flowdrive_planner.training.dagger.rounds import DaggerPlan, rollout_stage, train_stage
from flowdrive_planner.training.dataset import open_dataset
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.flowdrive import flowdrive_planner
from flowdrive_planner.world.simulation.score import score_simulation
from flowdrive_planner.world.simulation.suite import load_suite, lowest_suite_seed, suite_names
from flowdrive_planner.world.synthetic.export import load_shard, read_index
from flowdrive_planner.world.synthetic.scenarios import generate_scenario
from tests.training.helpers import TINY

TRAINING = [
    "loop.batch_size=4",
    "loop.progress=false",
    "loop.num_threads=1",
    "loop.checkpoint_every=1",
    "data.num_workers=0",
    "data.num_clusters=3",
]
ROLLOUT = RolloutConfig(mode="flowdrive", record_stride_s=0.5, simulation=SimulationConfig(steps=12))


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def base_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random network as the base model."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        net = FlowDriveNet(TINY)
    return save_checkpoint(tmp_path_factory.mktemp("base") / "base.pt", net)


def _plan(root: Path, data: Path, base: Path, **kwargs: Any) -> DaggerPlan:
    settings: dict = dict(rounds=1, scenarios_per_round=1, first_seed=123, steps_per_round=2, rollout=ROLLOUT)
    settings.update(kwargs)
    training = load_training_config("config/training/small_cpu.yaml", TRAINING)
    return DaggerPlan(root=root, data=data, training=training, base_model=base, **settings)


def test_rounds_use_fresh_training_seeds_below_every_suite(tmp_path: Path) -> None:
    plan = DaggerPlan(root=tmp_path, data=tmp_path, rounds=4, scenarios_per_round=50, first_seed=999_999_800)
    seeds = [seed for r in range(plan.rounds) for seed in plan.round_seeds(r)]
    assert len(set(seeds)) == 200 and min(seeds) == 999_999_800 and max(seeds) == 999_999_999
    suite_seeds = {case.seed for name in suite_names() for case in load_suite(name)[0]}
    assert {"synthetic-val", "synthetic-test", "synthetic-heldout"} <= set(suite_names()) and len(suite_seeds) == 450
    assert not set(seeds) & suite_seeds and max(seeds) < lowest_suite_seed() <= min(suite_seeds)
    with pytest.raises(ValueError, match="suites' seeds"):
        DaggerPlan(root=tmp_path, data=tmp_path, rounds=4, scenarios_per_round=51, first_seed=999_999_800)
    with pytest.raises(ValueError, match="first_seed"):
        DaggerPlan(root=tmp_path, data=tmp_path, first_seed=-1)


def test_recorded_states_follow_the_stride() -> None:
    assert record_iterations(ROLLOUT) == [5, 10]
    assert record_iterations(RolloutConfig()) == list(range(10, 150, 10))
    with pytest.raises(ValueError, match=r"multiple of the 0\.1 s step"):
        RolloutConfig(record_stride_s=0.25)
    with pytest.raises(ValueError, match="no state to relabel"):
        RolloutConfig(record_stride_s=2.0, simulation=SimulationConfig(steps=20))


def test_a_round_relabels_fine_tunes_and_resumes(
    exported_dataset: Path, base_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert "dagger" in SUBCOMMANDS
    plan = _plan(tmp_path, exported_dataset, base_model)
    assert plan.missing_input(0, "train") == plan.data_dir(0) / "index.json"
    index = rollout_stage(plan, 0, progress=False)
    data = read_index(index)
    scenario = generate_scenario(123)
    assert data["num_samples"] == 2 and data["num_scenarios"] == 1 and data["first_seed"] == 123
    assert data["scenario_types"] == {scenario.scenario_type: 2}
    assert data["feature_config"] == read_index(exported_dataset)["feature_config"]
    relabelled = open_dataset(plan.data_dir(0))
    assert len(relabelled) == 2 and relabelled.scenario_types() == [scenario.scenario_type] * 2
    frames = load_shard(plan.data_dir(0) / "shard_00000.npz")["frame"].tolist()
    assert frames == [scenario.start_index + 5, scenario.start_index + 10]
    assert relabelled.futures().shape == (2, 40, 3) and relabelled[1].features.ego_current_state.shape == (10,)
    # The learner's drive is scored as a suite scores it: the same learner driving alone scores the same.
    alone = run_scenario(scenario, flowdrive_planner("flowdrive", {"checkpoint": str(base_model)}), ROLLOUT.simulation)
    expected = score_simulation(alone, scenario).score
    assert 0.0 <= expected <= 1.0
    shard = plan.data_dir(0) / "shard_00000.npz"
    assert json.loads(scores_path(shard).read_text()) == {scenario.token: [scenario.scenario_type, expected]}
    assert data["dagger"]["learner_score"] == {
        "mean": expected,
        "scenarios": 1,
        "types": {scenario.scenario_type: expected},
    }

    model = train_stage(plan, 0)
    assert model == tmp_path / "round_0" / "model.pt"
    net = load_checkpoint(model)
    assert net.config == TINY
    start = load_checkpoint(base_model).state_dict()
    shift = max(float((v - start[k]).abs().max()) for k, v in net.state_dict().items())
    assert 0.0 < shift < 0.05  # fine-tuned from the base model, a few small steps away
    used = json.loads((tmp_path / "round_0" / "config.json").read_text())
    assert used["loop"]["init_checkpoint"] == str(base_model) and used["loop"]["max_steps"] == 2
    mixture = open_dataset(used["data"]["path"])
    assert len(mixture) == 24 + 2 and mixture.scenario_types()[-2:] == [scenario.scenario_type] * 2
    assert np.array_equal(mixture.futures()[-2:], relabelled.futures())

    # Finished stages are kept: nothing is simulated or trained again.
    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("a finished stage was redone")

    monkeypatch.setattr(rollout_module, "run_scenario", boom)
    monkeypatch.setattr("flowdrive_planner.training.launch.run_training", boom)
    stamps = (index.stat().st_mtime_ns, model.stat().st_mtime_ns)
    assert rollout_stage(plan, 0) == index and train_stage(plan, 0) == model
    assert (index.stat().st_mtime_ns, model.stat().st_mtime_ns) == stamps
    # An interrupted rollout keeps its finished shards: the index is rebuilt from them, unchanged.
    text = index.read_text()
    index.unlink()
    assert rollout_stage(plan, 0, progress=False).read_text() == text
    # Shards without a score file (written before scores were kept) give no score; a malformed file is refused.
    assert learner_score([shard.with_name("shard_00001.npz")]) is None
    scores_path(shard).write_text('{"syn_123": 0.5}')
    with pytest.raises(ValueError, match=r"token -> \[scenario type, score\]"):
        learner_score([shard])
    # The folder keeps its settings.
    with pytest.raises(ValueError, match="first_seed: 123 there, 124 now"):
        rollout_stage(_plan(tmp_path, exported_dataset, base_model, first_seed=124), 0)
    # Round 1 is driven by round 0's model; a round whose model is missing waits.
    longer = _plan(tmp_path, exported_dataset, base_model, rounds=2)
    assert longer.model_before(1) == model and longer.round_seeds(1) == range(124, 125)
    model.unlink()
    with pytest.raises(FileNotFoundError, match="train round 0 first"):
        rollout_stage(longer, 1)


def test_the_command_waits_for_missing_stages_and_refuses_suite_seeds(
    exported_dataset: Path, base_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    common = ["dagger", "--root", str(tmp_path), "--data", str(exported_dataset), "--base-model", str(base_model)]
    assert main([*common, "--stage", "train", "--no-progress"]) == 0
    assert f"training waits for {tmp_path / 'round_0' / 'data' / 'index.json'}" in capsys.readouterr().out
    assert not (tmp_path / "round_0").exists()
    assert main([*common, "--first-seed", "999999950", "--scenarios-per-round", "20", "--rounds", "3"]) == 1
    assert "reach the evaluation suites' seeds" in capsys.readouterr().err
