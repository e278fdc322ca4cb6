"""Scenario generation: determinism, type frequencies, clean and feasible expert logs, scenes."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.scene import Scene
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.scenarios import (
    SCENARIO_TYPES,
    SCENARIO_WEIGHTS,
    check_scenario,
    generate_scenario,
    sample_scenario_type,
    type_histogram,
)


@pytest.fixture(scope="module")
def lead_scenario():  # type: ignore[no-untyped-def]
    return generate_scenario(7, "stopping_with_lead")


def test_same_seed_gives_identical_scenarios(lead_scenario) -> None:  # type: ignore[no-untyped-def]
    again = generate_scenario(7, "stopping_with_lead")
    assert again.digest() == lead_scenario.digest()
    for name, array in lead_scenario.arrays().items():
        assert array.tobytes() == again.arrays()[name].tobytes(), name
    assert generate_scenario(8, "stopping_with_lead").digest() != lead_scenario.digest()


def test_drawn_type_matches_forced_type() -> None:
    seed = 11
    name = sample_scenario_type(seed)
    assert generate_scenario(seed).digest() == generate_scenario(seed, name).digest()


def test_type_frequencies_are_long_tailed() -> None:
    weights = np.array(list(SCENARIO_WEIGHTS.values()))
    assert weights.max() / weights.min() >= 20.0
    counts = type_histogram(range(3000))
    assert set(counts) == set(SCENARIO_TYPES) and all(count > 0 for count in counts.values())
    expected = {name: 3000 * w / weights.sum() for name, w in SCENARIO_WEIGHTS.items()}
    for name, count in counts.items():  # binomial: within 5 standard deviations
        assert abs(count - expected[name]) < 5.0 * np.sqrt(expected[name]) + 1.0, name
    assert counts["stationary_in_traffic"] > 10 * counts["overtaking_slow_lead"]


def test_unknown_type_is_rejected() -> None:
    with pytest.raises(ValueError, match="scenario_type"):
        generate_scenario(0, "flying")


def test_expert_log_is_clean_and_kinematically_feasible(lead_scenario) -> None:  # type: ignore[no-untyped-def]
    scenario = lead_scenario
    assert check_scenario(scenario) is None
    ego = scenario.ego
    assert ego.shape == (171, 11) and scenario.time_s[scenario.start_index] == 0.0
    assert np.all(np.abs(ego[:, StateIndex.STEERING_ANGLE]) < np.pi / 3)
    assert np.all(ego[:, StateIndex.VELOCITY_X] >= 0.0)
    assert np.all(ego[:, StateIndex.ACCELERATION_X] > -7.01) and np.all(ego[:, StateIndex.ACCELERATION_X] < 1.31)
    # Poses advance by the logged speed (no teleporting).
    step = np.linalg.norm(np.diff(ego[:, :2], axis=0), axis=-1)
    mean_speed = 0.5 * (ego[1:, StateIndex.VELOCITY_X] + ego[:-1, StateIndex.VELOCITY_X])
    assert np.allclose(step, mean_speed * 0.1, atol=0.02)
    assert ego[-1, StateIndex.VELOCITY_X] < 0.3  # the type: the ego stops behind its lead


def test_scene_at_gives_two_seconds_of_history(lead_scenario) -> None:  # type: ignore[no-untyped-def]
    scene = lead_scenario.scene_at(lead_scenario.start_index + 30)
    assert isinstance(scene, Scene)
    assert scene.ego.num_frames == 21 and scene.agents.num_frames == 21
    assert scene.ego.time_s[-1] == pytest.approx(3.0)
    assert scene.route_roadblock_ids == lead_scenario.route_roadblock_ids
    with pytest.raises(ValueError, match="index"):
        lead_scenario.scene_at(500)


@pytest.mark.parametrize(
    "name", ["starting_left_turn", "waiting_for_pedestrian_to_cross", "nudging_around_parked_vehicle"]
)
def test_rare_families_show_their_behaviour(name: str) -> None:
    scenario = generate_scenario(3, name)
    assert check_scenario(scenario) is None
    speed = scenario.ego[scenario.start_index :, StateIndex.VELOCITY_X]
    if name == "starting_left_turn":
        turn = np.unwrap(scenario.ego[:, StateIndex.HEADING])
        assert speed[0] < 0.1 and turn[-1] - turn[0] == pytest.approx(np.pi / 2, abs=0.25)
    elif name == "waiting_for_pedestrian_to_cross":
        assert speed.min() < 1.0
    else:
        path = scenario.road_network.path(scenario.intent.lane_ids)
        _, lateral = path.project(scenario.ego[:, :2])
        assert lateral.max() > 0.3  # nudged left around the obstacle
