"""A synthetic scenario as a devkit scenario: timing, ego log, objects, lights, features, the builder and config."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nuplan")

import nuplan.planning.script as devkit_script
import torch
from flowdrive_planner.feature_builders.network_input import assemble_features, flow_drive_feature_builders
from hydra import compose, initialize_config_dir
from nuplan.common.actor_state.tracked_objects_types import TrackedObjectType
from nuplan.planning.scenario_builder.scenario_filter import ScenarioFilter

from flowdrive_planner.nuplan.simulation.convert import ConversionConfig, SceneConverter
from flowdrive_planner.nuplan.synthetic.scenario import SyntheticScenario, scenario_token
from flowdrive_planner.nuplan.synthetic.scenario_builder import SyntheticScenarioBuilder
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES
from tests.nuplan.devkit_world import simulation_input

SEED, TYPE = 1_000_010_000, "starting_left_turn"  # a signalised junction of the synthetic-val suite
SIMULATION_DIR = str(Path(devkit_script.__file__).parent / "config" / "simulation")
SEARCHPATH = (
    "hydra.searchpath=[pkg://flowdrive_planner.config, pkg://nuplan.planning.script.config.common, "
    "pkg://nuplan.planning.script.experiments]"
)


@pytest.fixture(scope="module")
def scenario() -> SyntheticScenario:
    return SyntheticScenario(SEED, TYPE)


def _filter(**fields):  # type: ignore[no-untyped-def]
    values = dict(
        scenario_types=None,
        scenario_tokens=None,
        log_names=None,
        map_names=None,
        num_scenarios_per_type=None,
        limit_total_scenarios=None,
        timestamp_threshold_s=None,
        ego_displacement_minimum_m=None,
        expand_scenarios=False,
        remove_invalid_goals=True,
        shuffle=False,
    )
    values.update(fields)
    return ScenarioFilter(**values)


def test_timing_is_151_iterations_at_a_tenth_of_a_second(scenario: SyntheticScenario) -> None:
    assert scenario.get_number_of_iterations() == 151 and scenario.database_interval == pytest.approx(0.1)
    times = [scenario.get_time_point(i).time_us for i in range(151)]
    assert set(np.diff(times).tolist()) == {100_000}
    assert scenario.duration_s.time_s == pytest.approx(15.0)
    with pytest.raises(ValueError, match="iteration"):
        scenario.get_time_point(151)
    past = [t.time_us for t in scenario.get_past_timestamps(0, 2.0)]
    assert len(past) == 20 and past[-1] == times[0] - 100_000


def test_ego_states_are_the_expert_log_at_the_rear_axle(scenario: SyntheticScenario) -> None:
    log = scenario.source.ego
    for iteration in (0, 75, 150):
        state = scenario.get_ego_state_at_iteration(iteration)
        row = log[scenario.source.start_index + iteration]
        assert (state.rear_axle.x, state.rear_axle.y, state.rear_axle.heading) == pytest.approx(
            tuple(row[StateIndex.X : StateIndex.HEADING + 1])
        )
        assert state.dynamic_car_state.rear_axle_velocity_2d.x == pytest.approx(row[StateIndex.VELOCITY_X])
    past = list(scenario.get_ego_past_trajectory(0, time_horizon=2.2, num_samples=22))
    assert len(past) == 20  # the log holds 2 s of past
    assert past[-1].rear_axle.x == pytest.approx(log[scenario.source.start_index - 1, StateIndex.X])
    future = list(scenario.get_ego_future_trajectory(10, time_horizon=8.0, num_samples=16))
    assert len(future) == 16
    assert future[0].time_point.time_us - scenario.get_time_point(10).time_us == 500_000
    with pytest.raises(AssertionError, match=r"log ends 1\.0 s after iteration 140"):  # what log replay catches
        list(scenario.get_ego_future_trajectory(140, time_horizon=8.0, num_samples=16))


def test_tracked_objects_are_the_valid_agents_and_static_objects(scenario: SyntheticScenario) -> None:
    source = scenario.source
    frame = source.start_index + 30
    objects = scenario.get_tracked_objects_at_iteration(30).tracked_objects
    valid = np.flatnonzero(source.agents.valid[:, frame])
    assert len(objects) == len(valid) + len(source.static_objects)
    agents = objects.get_agents()
    assert sorted(agent.track_token for agent in agents) == sorted(source.agents.track_ids[i] for i in valid)
    first = agents[0]
    row = source.agents.track_ids.index(first.track_token)
    assert (first.center.x, first.center.y) == pytest.approx(tuple(source.agents.poses[row, frame, :2]))
    assert first.box.width == pytest.approx(source.agents.sizes[row, frame, 0])
    assert len({obj.token for obj in objects}) == len(objects)
    assert all(agent.tracked_object_type != TrackedObjectType.EGO for agent in agents)
    assert len(list(scenario.get_past_tracked_objects(0, time_horizon=2.2, num_samples=22))) == 20


def test_lights_and_route_use_the_map_ids(scenario: SyntheticScenario) -> None:
    source = scenario.source
    devkit_map = scenario.map_api
    lights = list(scenario.get_traffic_light_status_at_iteration(40))
    assert len(lights) == len(source.road_network.signals.lane_ids)
    for light, lane_id, status in zip(lights, source.road_network.signals.lane_ids, source.light_status[60]):
        assert devkit_map.source_id(str(light.lane_connector_id)) == lane_id
        assert light.status.name == ["GREEN", "YELLOW", "RED", "UNKNOWN"][int(status)]
    route = scenario.get_route_roadblock_ids()
    assert [devkit_map.source_id(b) for b in route] == list(source.route_roadblock_ids)
    goal = scenario.get_mission_goal()
    assert goal is not None and (goal.x, goal.y) == pytest.approx(tuple(source.mission_goal[:2]))


def test_scenario_scene_matches_the_embedded_world(scenario: SyntheticScenario) -> None:
    scene = SceneConverter(ConversionConfig(keep_yellow_lights=True)).from_scenario(scenario, 0)
    expected = scenario.source.scene_at(scenario.source.start_index)
    np.testing.assert_allclose(scene.ego.rear_axle, expected.ego.rear_axle, atol=1e-9)
    np.testing.assert_allclose(scene.ego.velocity, expected.ego.velocity, atol=1e-9)
    assert set(scene.agents.track_ids) == set(expected.agents.track_ids)
    for k, track in enumerate(scene.agents.track_ids):
        row = expected.agents.track_ids.index(track)
        valid = scene.agents.valid[k]
        np.testing.assert_array_equal(valid, expected.agents.valid[row])
        np.testing.assert_allclose(scene.agents.poses[k][valid], expected.agents.poses[row][valid], atol=1e-9)
    lights = {scenario.map_api.source_id(k): v for k, v in scene.traffic_lights.status.items()}
    assert lights == dict(expected.traffic_lights.status)


def test_scenario_and_simulation_features_of_one_frame_are_equal(scenario: SyntheticScenario) -> None:
    builders = flow_drive_feature_builders()
    from_scenario = assemble_features(
        {b.get_feature_unique_name(): b.get_features_from_scenario(scenario) for b in builders}
    )
    current_input, initialization = simulation_input(scenario)  # type: ignore[arg-type]
    from_simulation = assemble_features(
        {b.get_feature_unique_name(): b.get_features_from_simulation(current_input, initialization) for b in builders}
    )
    for key, value in from_scenario.as_dict().items():
        torch.testing.assert_close(value, getattr(from_simulation, key), rtol=0, atol=0)
    features = from_scenario
    assert int(features.lanes_is_route.sum()) > 0
    assert int((features.neighbor_agents_past.abs().sum((-1, -2)) > 0).sum()) > 0


def test_scenarios_pickle_as_seed_and_type(scenario: SyntheticScenario) -> None:
    clone = pickle.loads(pickle.dumps(scenario))
    assert clone.token == scenario.token == scenario_token(SEED, TYPE) and len(clone.token) == 16
    assert clone.initial_ego_state.rear_axle == scenario.initial_ego_state.rear_axle
    assert len(pickle.dumps(scenario)) < 500  # no generated arrays travel


def test_builder_returns_the_suite_narrowed_by_the_filter() -> None:
    builder = SyntheticScenarioBuilder(per_type=2)
    everything = builder.get_scenarios(_filter(), worker=None)  # type: ignore[arg-type]
    assert len(everything) == 2 * len(SCENARIO_TYPES)
    assert builder.get_scenario_type() is SyntheticScenario
    one_each = builder.get_scenarios(_filter(num_scenarios_per_type=1), worker=None)  # type: ignore[arg-type]
    assert sorted(s.scenario_type for s in one_each) == sorted(SCENARIO_TYPES)
    typed = builder.get_scenarios(_filter(scenario_types=["changing_lane"]), worker=None)  # type: ignore[arg-type]
    assert [s.scenario_type for s in typed] == ["changing_lane"] * 2
    token = everything[3].token
    assert [s.token for s in builder.get_scenarios(_filter(scenario_tokens=[token]), None)] == [token]  # type: ignore[arg-type]
    assert len(builder.get_scenarios(_filter(limit_total_scenarios=3), None)) == 3  # type: ignore[arg-type]
    assert len(builder.get_scenarios(_filter(limit_total_scenarios=0.5), None)) == len(SCENARIO_TYPES)  # type: ignore[arg-type]
    nuplan_logs = _filter(log_names=["2021.07.16.20.45.29_veh-35_01095_01486"])  # the devkit's default filter
    assert len(builder.get_scenarios(nuplan_logs, None)) == len(everything)  # type: ignore[arg-type]
    own_log = _filter(log_names=[everything[0].log_name])
    assert [s.token for s in builder.get_scenarios(own_log, None)] == [everything[0].token]  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="per_type"):
        SyntheticScenarioBuilder(per_type=0)
    with pytest.raises(
        ValueError, match=r"'synthetic-heldout' uses the \['tight'\] map style.*standard scenarios only"
    ):
        SyntheticScenarioBuilder(suite="synthetic-heldout").all_scenarios()


def test_config_composes_and_builds_through_the_devkit_builders() -> None:
    from nuplan.planning.script.builders.scenario_building_builder import build_scenario_builder
    from nuplan.planning.script.builders.scenario_filter_builder import build_scenario_filter

    with initialize_config_dir(config_dir=SIMULATION_DIR, version_base=None):
        cfg = compose(
            "default_simulation",
            overrides=[
                "+simulation=closed_loop_nonreactive_agents",
                "scenario_builder=synthetic",
                "scenario_filter=synthetic",
                "scenario_builder.per_type=1",
                "scenario_filter.limit_total_scenarios=2",
                SEARCHPATH,
            ],
        )
    builder = build_scenario_builder(cfg)
    assert isinstance(builder, SyntheticScenarioBuilder) and builder.per_type == 1
    assert builder.vehicle_parameters.wheel_base == pytest.approx(3.089)
    scenarios = builder.get_scenarios(build_scenario_filter(cfg.scenario_filter), worker=None)  # type: ignore[arg-type]
    assert [s.scenario_type for s in scenarios] == list(SCENARIO_TYPES[:2])
