"""The run_training model wrapper: the three features through the devkit's feature cache, the flow loss through the
devkit's interfaces, eval-mode trajectories, EMA, Lightning checkpoints for the planner (the configs:
test_model_configs.py)."""

from __future__ import annotations

import math
import pickle
import types
from pathlib import Path
from typing import Any, Dict, List, Tuple

import pytest

pytest.importorskip("nuplan")

import pytorch_lightning as pl
import torch
from flowdrive_planner.feature_builders.network_input import FEATURE_NAMES, assemble_features
from flowdrive_planner.feature_builders.scene_feature_builder import SceneFeatureBuilder
from nuplan.planning.training.data_loader.scenario_dataset import ScenarioDataset
from nuplan.planning.training.modeling.lightning_module_wrapper import LightningModuleWrapper
from nuplan.planning.training.preprocessing.feature_collate import FeatureCollate
from nuplan.planning.training.preprocessing.feature_preprocessor import FeaturePreprocessor
from nuplan.planning.training.preprocessing.features.trajectory import Trajectory
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

from flowdrive_planner.flow.loss import flow_matching_loss
from flowdrive_planner.model import CheckpointError
from flowdrive_planner.model.ema import EMA
from flowdrive_planner.model.loading import clear_network_cache
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import (
    convert_lightning_checkpoint,
    sanitize_lightning_checkpoint,
)
from flowdrive_planner.nuplan.simulation.planner import load_planner_network
from flowdrive_planner.nuplan.training.ema_callback import FlowDriveEMACallback
from flowdrive_planner.nuplan.training.flow_objective import FlowMatchingObjective
from flowdrive_planner.nuplan.training.model_wrapper import FLOW_INPUT_KEY, TRAJECTORY_KEY, FlowDriveModel
from flowdrive_planner.nuplan.training.safe_checkpoint_callback import SafeCheckpointCallback
from flowdrive_planner.planning.candidates import decode_candidates
from flowdrive_planner.training.augmentation import AugmentationConfig
from flowdrive_planner.training.dataset import TrainingBatch
from flowdrive_planner.training.trainer import Trainer, future_to_state
from tests.nuplan.devkit_world import RoadScenario, simulation_input

SMALL = {
    "hidden_dim": 32,
    "num_heads": 2,
    "encoder_depth": 1,
    "decoder_depth": 1,
    "mixer_token_dim": 16,
    "mixer_channel_dim": 32,
    "time_frequency_dim": 64,
    "dropout": 0.0,
    "drop_path": 0.0,
}
PL2 = int(pl.__version__.split(".")[0]) >= 2
Batch = Tuple[Dict[str, Any], Dict[str, Any], List[Any]]


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Any:
    """One torch thread (tiny networks; several threads only contend on the shared CI cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _model(seed: int = 0, **kwargs: Any) -> FlowDriveModel:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return FlowDriveModel(network=SMALL, **kwargs)


def _dataset(model: FlowDriveModel, scenarios: List[Any], cache: Path) -> ScenarioDataset:
    """The devkit's training dataset over ``scenarios`` with the model's builders and a feature cache at ``cache``
    (what ``run_training`` builds: ``py_func=cache`` fills the cache, ``py_func=train`` reads it)."""
    preprocessor = FeaturePreprocessor(
        cache_path=str(cache),
        force_feature_computation=False,
        feature_builders=model.get_list_of_required_feature(),
        target_builders=model.get_list_of_computed_target(),
    )
    return ScenarioDataset(scenarios, preprocessor)


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> Batch:
    """Three devkit scenarios through the model's own three feature builders and target builder, cached, read
    back from the cache and collated like the devkit's training data loader."""
    model = _model()
    scenarios = [RoadScenario(start_x=x) for x in (-10.0, 0.0, 10.0)]
    cache = tmp_path_factory.mktemp("feature_cache")
    filled = [_dataset(model, scenarios, cache)[index] for index in range(len(scenarios))]  # py_func=cache
    assert len(filled) == len(scenarios)
    dataset = _dataset(model, scenarios, cache)  # py_func=train: read from the cache
    return FeatureCollate()([dataset[index] for index in range(len(scenarios))])  # type: ignore[return-value]


def _future(batch: Batch) -> torch.Tensor:
    return torch.as_tensor(batch[1][TRAJECTORY_KEY].data, dtype=torch.float32)


def _copy(generator: torch.Generator) -> torch.Generator:
    clone = torch.Generator()
    clone.set_state(generator.get_state())
    return clone


# --------------------------------------------------------------------------------------------------------------------
def test_the_model_lists_the_three_builders_and_trains_from_their_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = _model()
    builders = model.get_list_of_required_feature()
    assert [b.get_feature_unique_name() for b in builders] == list(FEATURE_NAMES)
    assert all(b.scenes is builders[0].scenes for b in builders)  # one scene conversion per scenario
    scenarios = [RoadScenario(start_x=x) for x in (-10.0, 0.0, 10.0)]
    computed = [_dataset(model, scenarios, tmp_path)[index] for index in range(3)]  # py_func=cache
    for scenario in scenarios:
        folder = tmp_path / scenario.log_name / scenario.scenario_type / scenario.token
        assert sorted(p.name for p in folder.iterdir()) == sorted(f"{n}.gz" for n in (*FEATURE_NAMES, TRAJECTORY_KEY))

    def refuse(*args: object) -> None:
        raise AssertionError("the features must come from the cache")

    monkeypatch.setattr(SceneFeatureBuilder, "get_features_from_scenario", refuse)
    loaded = [_dataset(model, scenarios, tmp_path)[index] for index in range(3)]  # py_func=train
    for (features, _, _), (cached, _, _) in zip(computed, loaded):
        assert sorted(cached) == sorted(FEATURE_NAMES)
        for name in FEATURE_NAMES:
            for key, value in features[name].data.items():
                torch.testing.assert_close(cached[name].data[key], value, rtol=0, atol=0)
    features, targets, batch_scenarios = FeatureCollate()(loaded)
    assert assemble_features(features).batch_size == 3
    objective = FlowMatchingObjective({})
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = [p.detach().clone() for p in model.parameters()]
    loss = objective.compute(model.train()(features), targets, batch_scenarios)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    assert torch.isfinite(loss) and any(not torch.equal(a, b) for a, b in zip(before, model.parameters()))


def test_training_forward_and_objective_give_our_trainers_loss(batch: Batch) -> None:
    model = _model().train()
    objective = FlowMatchingObjective({}, seed=3)
    predictions = model(batch[0])
    assert set(predictions) == {FLOW_INPUT_KEY}  # training mode: no computation, no trajectory
    # the reference: our trainer's own loss code (Trainer.loss) on the same raw batch with the same stream
    reference_generator = _copy(objective.training_generator())
    features = assemble_features(batch[0])
    config = types.SimpleNamespace(augmentation=AugmentationConfig(), loop=types.SimpleNamespace(time_sampling="grid"))
    trainer_stub = types.SimpleNamespace(
        device=torch.device("cpu"), net=model.net, model=model.net, generator=reference_generator, config=config
    )
    training_batch = TrainingBatch(features, _future(batch), ("a", "b", "c"), torch.arange(3))
    expected = Trainer.loss(trainer_stub, training_batch)  # type: ignore[arg-type]
    loss = objective.compute(predictions, batch[1], batch[2])
    assert torch.isfinite(loss) and loss.requires_grad
    torch.testing.assert_close(loss, expected, rtol=0, atol=0)
    # the augmentation did run (the scenes drive at > 2 m/s): the loss differs from the unaugmented one
    plain = FlowMatchingObjective({}, seed=3, augmentation={"enabled": False}).compute(predictions, batch[1], batch[2])
    assert not torch.equal(plain, loss)


def test_the_loss_is_the_closed_form_at_given_noise_and_times(batch: Batch) -> None:
    model = _model().train()
    flow_input = model(batch[0])[FLOW_INPUT_KEY]
    objective = FlowMatchingObjective({}, augmentation={"enabled": False})
    noise = torch.randn(3, 40, 4, generator=torch.Generator().manual_seed(1))
    t = torch.tensor([0.0, 0.25, 0.9])
    terms = objective.terms(flow_input, _future(batch), noise=noise, t=t)
    x = model.net.state_normalizer.normalize(future_to_state(_future(batch)))
    x_t = (1.0 - t[:, None, None]) * noise + t[:, None, None] * x
    velocity = model.net(flow_input.features, x_t, t)
    torch.testing.assert_close(terms.loss, torch.mean((velocity - (x - noise)) ** 2))
    torch.testing.assert_close(
        terms.loss, flow_matching_loss(model.net, model.net.encode(flow_input.features), x, noise=noise, t=t)
    )


def test_scenario_type_weights_scale_each_samples_squared_error(batch: Batch) -> None:
    model = _model().train()
    predictions = model(batch[0])
    weighted = FlowMatchingObjective({"unknown": 1.0, batch[2][0].scenario_type: 3.0}, augmentation={"enabled": False})
    plain = FlowMatchingObjective({}, augmentation={"enabled": False})
    generator = _copy(plain.training_generator())
    terms = plain.terms(predictions[FLOW_INPUT_KEY], _future(batch), generator)
    # every RoadScenario has the same type, so every sample weighs 3
    torch.testing.assert_close(weighted.compute(predictions, batch[1], batch[2]), 3.0 * terms.loss)


def test_the_objective_pickles_with_its_stream() -> None:
    """Lightning 1.x pickles the objectives into every checkpoint (a torch.Generator itself does not pickle)."""
    objective = FlowMatchingObjective({}, seed=5)
    objective.training_generator().manual_seed(11)
    clone = pickle.loads(pickle.dumps(objective))
    assert torch.equal(clone.training_generator().get_state(), objective.training_generator().get_state())
    assert clone.augmentation == objective.augmentation


def test_a_few_steps_on_one_batch_overfit_it(batch: Batch) -> None:
    model = _model()
    objective = FlowMatchingObjective({}, augmentation={"enabled": False})

    def validation_loss() -> float:
        model.eval()
        with torch.no_grad():
            return float(objective.compute(model(batch[0]), batch[1], batch[2]))

    before = validation_loss()
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(30):
        model.train()
        loss = objective.compute(model(batch[0]), batch[1], batch[2])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = validation_loss()
    assert validation_loss() == after  # the validation draws are fixed by the scenario tokens
    assert after < 0.5 * before, (before, after)


def test_eval_forward_returns_one_euler_sample_as_a_devkit_trajectory(batch: Batch) -> None:
    model = _model(sampling_steps=4, sampling_seed=7).eval()
    with torch.no_grad():
        predictions = model(batch[0])
        again = model(batch[0])
        trajectory = predictions[TRAJECTORY_KEY]
        assert isinstance(trajectory, Trajectory)
        assert tuple(trajectory.data.shape) == (3, 40, 3) and bool(torch.isfinite(trajectory.data).all())
        torch.testing.assert_close(trajectory.data, again[TRAJECTORY_KEY].data, rtol=0, atol=0)
        # by hand: noise from the seed, 4 uniform Euler steps, decoded to (x, y, heading)
        context = model.net.encode(assemble_features(batch[0]))
        x = torch.randn(3, 1, 40, 4, generator=torch.Generator().manual_seed(7)).reshape(3, 40, 4)
        for i in range(4):
            x = x + 0.25 * model.net.velocity(x, torch.full((3,), i / 4), context)
        torch.testing.assert_close(trajectory.data, decode_candidates(x, model.net.state_normalizer))
    assert predictions[FLOW_INPUT_KEY].training is False and predictions[FLOW_INPUT_KEY].context is not None


def test_sample_in_training_feeds_the_devkit_displacement_metrics(batch: Batch) -> None:
    from nuplan.planning.training.modeling.metrics.planning_metrics import AverageDisplacementError

    model = _model(sample_in_training=True).train()
    predictions = model(batch[0])
    assert set(predictions) == {FLOW_INPUT_KEY, TRAJECTORY_KEY}
    assert not predictions[TRAJECTORY_KEY].data.requires_grad  # a no-grad sample next to the flow input
    error = AverageDisplacementError().compute(predictions, batch[1])
    poses = predictions[TRAJECTORY_KEY].data[..., :2]
    expected = torch.norm(poses - _future(batch)[..., :2], dim=-1).mean()
    torch.testing.assert_close(error, expected)


def test_the_devkit_ml_planner_drives_the_wrapper() -> None:
    from nuplan.planning.simulation.planner.ml_planner.ml_planner import MLPlanner

    scenario = RoadScenario()
    current_input, initialization = simulation_input(scenario)
    planner = MLPlanner(_model())
    planner.initialize(initialization)
    try:
        trajectory = planner.compute_trajectory(current_input)
    finally:
        torch.set_grad_enabled(True)  # MLPlanner.initialize switches gradients off for the process
    states = trajectory.get_sampled_trajectory()
    assert len(states) == 41  # the current state + 40 poses
    assert states[0].time_point == current_input.iteration.time_point
    assert math.isclose((states[-1].time_us - states[0].time_us) * 1e-6, 4.0)


def test_bad_settings_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"network.num_agents=32 vs features.num_agents=8"):
        FlowDriveModel(network=SMALL, features={"num_agents": 8})
    from nuplan.planning.simulation.trajectory.trajectory_sampling import TrajectorySampling

    with pytest.raises(ValueError, match="future_trajectory_sampling"):
        FlowDriveModel(network=SMALL, future_trajectory_sampling=TrajectorySampling(num_poses=16, time_horizon=8.0))
    with pytest.raises(ValueError, match=r"ModelConfig: unknown keys \['hidden_size'\]"):
        FlowDriveModel(network={"hidden_size": 3})
    with pytest.raises(ValueError, match="time_sampling"):
        FlowMatchingObjective({}, time_sampling="cosine")
    with pytest.raises(ValueError, match="unknown keys"):
        FlowMatchingObjective({}, augmentation={"probabilty": 0.5})
    with pytest.raises(ValueError, match=FLOW_INPUT_KEY):
        FlowMatchingObjective({}).compute({TRAJECTORY_KEY: None}, {}, [])  # type: ignore[dict-item]


# --------------------------------------------------------------------------------------------------------------------
def _lightning_module(model: FlowDriveModel) -> LightningModuleWrapper:
    optimizer = OmegaConf.create({"_target_": "torch.optim.Adam", "_convert_": "all", "lr": 1e-3})
    return LightningModuleWrapper(
        model=model, objectives=[FlowMatchingObjective({})], metrics=[], batch_size=3, optimizer=optimizer
    )


def _outputs(net: Any, batch: Batch) -> torch.Tensor:
    features = assemble_features(batch[0])
    x_t = torch.randn(3, 40, 4, generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        return net(features, x_t, torch.tensor([0.1, 0.5, 0.9]))


def test_a_lightning_state_dict_loads_through_load_planner_network(batch: Batch, tmp_path: Path) -> None:
    model = _model()
    module = _lightning_module(model)
    ema = EMA(model.net)
    model.attach_ema(ema)
    ema.update(model.net)
    with torch.no_grad():  # the trained weights move on; the EMA keeps the old ones
        for parameter in model.net.parameters():
            parameter.add_(0.05)
    raw = _outputs(model.net, batch)
    with ema.averaged(model.net):
        averaged = _outputs(model.net, batch)
    assert not torch.allclose(raw, averaged)
    checkpoint: Dict[str, Any] = {
        "epoch": 1,
        "global_step": 3,
        "pytorch-lightning_version": pl.__version__,
        "state_dict": module.state_dict(),
        "hyper_parameters": dict(module.hparams),
    }
    unsafe = tmp_path / "unsafe.ckpt"
    torch.save(checkpoint, unsafe)
    clear_network_cache()
    with pytest.raises(CheckpointError, match="weights_only=True"):
        load_planner_network(str(unsafe), "lightning", torch.device("cpu"), None)
    dropped = sanitize_lightning_checkpoint(checkpoint)
    assert dropped == [
        "hyper_parameters['objectives'][0] (flowdrive_planner.nuplan.training.flow_objective.FlowMatchingObjective)"
    ]
    assert checkpoint["hyper_parameters"]["optimizer"] == {
        "_target_": "torch.optim.Adam",
        "_convert_": "all",
        "lr": 1e-3,
    }
    path = tmp_path / "epoch=1.ckpt"
    torch.save(checkpoint, path)
    net = load_planner_network(str(path), "lightning", torch.device("cpu"), None)
    assert net.config == model.net.config and not net.training
    torch.testing.assert_close(_outputs(net, batch), averaged, rtol=0, atol=0)  # the EMA weights by default
    converted = convert_lightning_checkpoint(path, tmp_path / "raw.pt", use_ema=False)
    torch.testing.assert_close(
        _outputs(load_planner_network(str(converted), "flowdrive", torch.device("cpu"), None), batch),
        raw,
        rtol=0,
        atol=0,
    )
    # the devkit's own loader path (ml_planner) accepts the sanitized file and restores the model
    restored = LightningModuleWrapper.load_from_checkpoint(str(path), model=_model(seed=1)).model
    torch.testing.assert_close(_outputs(restored.net, batch), raw, rtol=0, atol=0)
    # a foreign Lightning checkpoint is named as such
    other = tmp_path / "other.ckpt"
    torch.save({"state_dict": {"model.weight": torch.zeros(2)}}, other)
    with pytest.raises(CheckpointError, match="model=flow_drive_model"):
        load_planner_network(str(other), "lightning", torch.device("cpu"), None)
    clear_network_cache()


def test_extra_state_of_another_network_config_is_rejected_naming_the_field() -> None:
    state = _model().state_dict()
    other = FlowDriveModel(network={**SMALL, "hidden_dim": 16})
    with pytest.raises(ValueError, match="hidden_dim"):
        other.load_state_dict({**other.state_dict(), "_extra_state": state["_extra_state"]})


def _identity(item: Any) -> Any:
    return item


def _trainer(max_steps: int, callbacks: List[pl.Callback]) -> pl.Trainer:
    if PL2:
        options: Dict[str, Any] = {
            "enable_checkpointing": False,
            "enable_progress_bar": False,
            "enable_model_summary": False,
            "accelerator": "cpu",
            "devices": 1,
        }
    else:
        options = {"checkpoint_callback": False, "progress_bar_refresh_rate": 0, "weights_summary": None}
    return pl.Trainer(
        max_steps=max_steps,
        max_epochs=1,
        logger=False,
        num_sanity_val_steps=0,
        limit_val_batches=1,
        callbacks=callbacks,
        **options,
    )


def test_lightning_fit_with_the_ema_callback_saves_a_checkpoint_the_planner_loads(batch: Batch, tmp_path: Path) -> None:
    model = _model()
    module = _lightning_module(model)
    callback = FlowDriveEMACallback(max_decay=0.9999)
    loader = DataLoader([batch] * 3, batch_size=None, collate_fn=_identity)
    trainer = _trainer(3, [callback, SafeCheckpointCallback()])
    trainer.fit(module, loader, DataLoader([batch], batch_size=None, collate_fn=_identity))  # positional: PL 1.x / 2.x
    ema = model.ema
    assert ema is not None and ema.num_updates == 3  # one update per optimizer step
    raw = _outputs(model.net, batch)
    with ema.averaged(model.net):
        averaged = _outputs(model.net, batch)
        model.eval()
        with torch.no_grad():
            expected_val = FlowMatchingObjective({}).compute(model(batch[0]), batch[1], batch[2])
    assert not torch.allclose(raw, averaged)
    # validation ran on the EMA weights, and the trained weights came back afterwards
    torch.testing.assert_close(trainer.callback_metrics["loss/val_loss"], expected_val)
    path = tmp_path / "fit.ckpt"
    trainer.save_checkpoint(str(path))
    clear_network_cache()
    if PL2:  # the callback made the file loadable with weights_only=True
        net = load_planner_network(str(path), "lightning", torch.device("cpu"), None)
    else:  # Lightning 1.x checkpoints need the trusted conversion
        with pytest.raises(CheckpointError, match="convert_lightning_checkpoint"):
            load_planner_network(str(path), "lightning", torch.device("cpu"), None)
        net = load_planner_network(
            str(convert_lightning_checkpoint(path, tmp_path / "fit.pt", trusted=True)),
            "flowdrive",
            torch.device("cpu"),
            None,
        )
    torch.testing.assert_close(_outputs(net, batch), averaged, rtol=0, atol=0)
    clear_network_cache()
    # resume: a fresh module restores the EMA from the model's extra state when the callback attaches it
    fresh = _lightning_module(_model(seed=2))
    fresh.load_state_dict(torch.load(path, weights_only=False)["state_dict"])
    restored = FlowDriveEMACallback().ema(fresh)
    assert restored.num_updates == 3
    for name, value in ema.shadow.items():
        torch.testing.assert_close(restored.shadow[name], value, rtol=0, atol=0)


def test_a_checkpoint_written_during_ema_validation_keeps_the_trained_weights(batch: Batch) -> None:
    model = _model()
    module = _lightning_module(model)
    callback = FlowDriveEMACallback()
    ema = callback.ema(module)
    with torch.no_grad():
        for parameter in model.net.parameters():
            parameter.add_(0.05)
    trained = {name: p.detach().clone() for name, p in model.net.named_parameters()}
    callback.on_validation_start(None, module)  # type: ignore[arg-type]  # the EMA weights are swapped in
    for name, p in model.net.named_parameters():
        torch.testing.assert_close(p, ema.shadow[name], rtol=0, atol=0)
    checkpoint = {"state_dict": module.state_dict()}  # what Lightning 1.x saves during validation
    callback.on_save_checkpoint(None, module, checkpoint)  # type: ignore[arg-type]
    callback.on_validation_end(None, module)  # type: ignore[arg-type]
    for name, value in trained.items():
        torch.testing.assert_close(checkpoint["state_dict"][f"model.net.{name}"], value, rtol=0, atol=0)
        torch.testing.assert_close(dict(model.net.named_parameters())[name], value, rtol=0, atol=0)
    shadow = checkpoint["state_dict"]["model._extra_state"]["ema"]["shadow"]
    assert all(torch.equal(shadow[name], ema.shadow[name]) for name in trained)
