"""Recorded runs: the record round trip, the scene it rebuilds, the scored candidates and the refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flowdrive_planner.world.replay import record_scenario
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
from flowdrive_planner.world.simulation.failures import Infraction
from flowdrive_planner.world.simulation.interface import SimTrajectory
from flowdrive_planner.world.simulation.record import (
    read_record,
    record_from_result,
    record_path,
    replay_scene,
    write_record,
)
from flowdrive_planner.world.simulation.suite import SuiteCase, run_case
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

INFRACTIONS = (Infraction("rear", 0.2, 4.5, "agent_3", "vehicle"), Infraction("red_light", 0.3, 2.0))


def test_a_record_round_trips_and_rebuilds_the_scenes_the_planner_saw(tmp_path: Path) -> None:
    scenario = generate_scenario(2, "following_lane_with_lead")
    result = run_scenario(scenario, make_planner("pdm_closed", scenario), SimulationConfig(steps=4, record_plans=True))
    record = record_from_result(result, scenario, INFRACTIONS, 0.25)
    path = write_record(record_path(tmp_path / "runs", scenario.token), record)
    assert path == tmp_path / "runs" / f"{scenario.token}.npz"
    back = read_record(path)
    assert (back.token, back.scenario_type, back.seed, back.planner) == (
        scenario.token,
        scenario.scenario_type,
        2,
        "pdm_closed",
    )
    assert back.steps == 4 and back.score == 0.25 and back.infractions == INFRACTIONS
    np.testing.assert_array_equal(back.ego, result.ego)
    np.testing.assert_array_equal(back.agents.poses, result.agents.poses)
    np.testing.assert_array_equal(back.light_status, scenario.light_status[20:25])
    for step, plan in enumerate(result.plans):
        np.testing.assert_array_equal(back.plan(step), plan.poses)
        candidates, scores = back.step_candidates(step)
        assert plan.candidates is not None and plan.candidate_scores is not None
        assert candidates is not None and candidates.shape == plan.candidates.shape
        np.testing.assert_allclose(candidates, plan.candidates, atol=0.05)  # float16 offsets from the ego
        np.testing.assert_allclose(scores, plan.candidate_scores, rtol=1e-6)
        np.testing.assert_array_equal(back.candidates[step], record.candidates[step])  # type: ignore[index]
    for step in (0, 3):
        replayed, original = replay_scene(back, scenario, step), scene_at(result, scenario, step)
        np.testing.assert_array_equal(replayed.ego.rear_axle, original.ego.rear_axle)
        np.testing.assert_array_equal(replayed.agents.poses, original.agents.poses)
        assert replayed.agents.track_ids == original.agents.track_ids
        assert replayed.traffic_lights.status == original.traffic_lights.status
    assert back.step_of(0.3) == 3
    with pytest.raises(ValueError, match=r"expected a recorded time in \[0.0, 0.3\] s, got 0.4"):
        back.step_of(0.4)


def test_a_planner_without_candidates_records_none_and_plans_of_any_length(tmp_path: Path) -> None:
    scenario = generate_scenario(1, "starting_left_turn")
    result = run_scenario(scenario, make_planner("expert", scenario), SimulationConfig(steps=3, record_plans=True))
    back = read_record(write_record(tmp_path / "x.npz", record_from_result(result, scenario)))
    assert back.candidates is None and back.candidate_scores is None and back.score is None
    assert back.step_candidates(1) == (None, None)
    assert [back.plan(s).shape[0] for s in range(3)] == [p.poses.shape[0] for p in result.plans]


def test_refusals(tmp_path: Path) -> None:
    scenario = generate_scenario(2, "following_lane_with_lead")
    unrecorded = run_scenario(scenario, make_planner("constant_velocity", scenario), SimulationConfig(steps=2))
    with pytest.raises(ValueError, match="expected 2 recorded plans"):
        record_from_result(unrecorded, scenario)
    result = run_scenario(
        scenario, make_planner("constant_velocity", scenario), SimulationConfig(steps=2, record_plans=True)
    )
    record = record_from_result(result, scenario)
    with pytest.raises(ValueError, match="the record is of syn_0000000002"):
        replay_scene(record, generate_scenario(3, "following_lane_with_lead"), 0)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a flowdrive run record"):
        read_record(tmp_path / "other.npz")
    np.savez(tmp_path / "future.npz", meta=np.array('{"version": 99}'))
    with pytest.raises(ValueError, match="expected record version 1, got 99"):
        read_record(tmp_path / "future.npz")
    times, poses = np.array([0.0, 0.1]), np.zeros((2, 3))
    with pytest.raises(ValueError, match="candidate_scores: expected candidates"):
        SimTrajectory(times, poses, None, np.zeros(2))
    with pytest.raises(ValueError, match="candidate_scores"):
        SimTrajectory(times, poses, np.zeros((3, 2, 3)), np.zeros(2))


def test_run_case_writes_the_record_from_the_worker(tmp_path: Path) -> None:
    case = SuiteCase(2, "following_lane_with_lead")
    score = run_case((case, "constant_velocity", False, {}, str(tmp_path)))
    record = read_record(tmp_path / "syn_0000000002.npz")
    assert record.steps == 150 and record.score == score.score and record.infractions == score.infractions
    assert run_case((case, "constant_velocity", False, {})) == score  # without a folder: the same score


def test_a_record_keeps_the_map_style_and_old_records_read_as_standard(tmp_path: Path) -> None:
    scenario = generate_scenario(4, "starting_left_turn", "tight")
    result = run_scenario(
        scenario, make_planner("constant_velocity", scenario), SimulationConfig(steps=2, record_plans=True)
    )
    path = write_record(record_path(tmp_path, scenario.token), record_from_result(result, scenario))
    back = read_record(path)
    assert (back.token, back.map_style) == ("syn_tight_0000000004", "tight")
    regenerated = record_scenario(back)
    assert regenerated.map_style == "tight" and regenerated.digest() == scenario.digest()
    replay_scene(back, regenerated, 1)  # the regenerated scenario is the recorded one
    with np.load(path) as data:  # a record written before map styles: no map_style in its meta
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["map_style"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    assert read_record(tmp_path / "old.npz").map_style == "standard"
