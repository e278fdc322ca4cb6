"""The run_training model wrapper: the three features through the devkit's feature cache, the flow loss through the
devkit's interfaces, eval-mode trajectories, EMA, Lightning checkpoints for the planner (the configs:
test_model_configs.py)."""

from __future__ import annotations

import math
import pickle
import types
from pathlib import Path

import pytest

pytest.importorskip("nuplan")

import torch
from flowdrive_planner.feature_builders.network_input import FEATURE_NAMES, assemble_features
from flowdrive_planner.feature_builders.scene_feature_builder import SceneFeatureBuilder
from nuplan.planning.training.preprocessing.feature_collate import FeatureCollate
from nuplan.planning.training.preprocessing.features.trajectory import Trajectory

from flowdrive_planner.flow.loss import flow_matching_loss
from flowdrive_planner.nuplan.training.flow_objective import FlowMatchingObjective
from flowdrive_planner.nuplan.training.model_wrapper import FLOW_INPUT_KEY, TRAJECTORY_KEY, FlowDriveModel
from flowdrive_planner.planning.candidates import decode_candidates
from flowdrive_planner.training.augmentation import AugmentationConfig
from flowdrive_planner.training.dataset import TrainingBatch
from flowdrive_planner.training.trainer import Trainer, future_to_state
from tests.nuplan.devkit_world import RoadScenario, simulation_input
from tests.nuplan.training.wrapper_helpers import SMALL, Batch, scenario_dataset, small_model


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
    model = small_model()
    builders = model.get_list_of_required_feature()
    assert [b.get_feature_unique_name() for b in builders] == list(FEATURE_NAMES)
    assert all(b.scenes is builders[0].scenes for b in builders)  # one scene conversion per scenario
    scenarios = [RoadScenario(start_x=x) for x in (-10.0, 0.0, 10.0)]
    computed = [scenario_dataset(model, scenarios, tmp_path)[index] for index in range(3)]  # py_func=cache
    for scenario in scenarios:
        folder = tmp_path / scenario.log_name / scenario.scenario_type / scenario.token
        assert sorted(p.name for p in folder.iterdir()) == sorted(f"{n}.gz" for n in (*FEATURE_NAMES, TRAJECTORY_KEY))

    def refuse(*args: object) -> None:
        raise AssertionError("the features must come from the cache")

    monkeypatch.setattr(SceneFeatureBuilder, "get_features_from_scenario", refuse)
    loaded = [scenario_dataset(model, scenarios, tmp_path)[index] for index in range(3)]  # py_func=train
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
    model = small_model().train()
    objective = FlowMatchingObjective({}, seed=3)
    predictions = model(batch[0])
    assert set(predictions) == {FLOW_INPUT_KEY}  # training mode: no computation, no trajectory
    # the reference: our trainer's own loss code (Trainer.loss) on the same raw batch with the same stream
    reference_generator = _copy(objective.training_generator())
    features = assemble_features(batch[0])
    config = types.SimpleNamespace(augmentation=AugmentationConfig(), loop=types.SimpleNamespace(time_sampling="grid"))
    trainer_stub = types.SimpleNamespace(
        device=torch.device("cpu"),
        net=model.net,
        model=model.net,
        streams=types.SimpleNamespace(generator=reference_generator),
        config=config,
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
    model = small_model().train()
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
    model = small_model().train()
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
    model = small_model()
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
    model = small_model(sampling_steps=4, sampling_seed=7).eval()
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

    model = small_model(sample_in_training=True).train()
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
    planner = MLPlanner(small_model())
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
