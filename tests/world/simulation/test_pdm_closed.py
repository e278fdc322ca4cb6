"""``--planner pdm_closed`` in the embedded world: registered, plans from the scene alone, a short closed loop."""

from __future__ import annotations

import numpy as np

from flowdrive_planner.world.simulation.baselines import PLANNERS, make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
from flowdrive_planner.world.simulation.interface import SimInput, SimSetup
from flowdrive_planner.world.simulation.pdm_closed import PdmClosedSimPlanner
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def test_pdm_closed_drives_a_short_embedded_scenario_from_the_scene_alone() -> None:
    assert "pdm_closed" in PLANNERS
    scenario = generate_scenario(2, "following_lane_with_lead")
    planner = make_planner("pdm_closed", scenario)
    assert isinstance(planner, PdmClosedSimPlanner) and planner.name() == "pdm_closed"
    result = run_scenario(scenario, planner, SimulationConfig(steps=20, record_plans=True))
    plan = result.plans[-1]
    assert plan.poses.shape == (81, 3) and plan.candidates is not None and plan.candidates.shape == (15, 41, 3)
    assert np.allclose(np.diff(plan.time_s), 0.1)
    travelled = np.linalg.norm(result.ego[-1, :2] - result.ego[0, :2])
    assert result.ego[0, 3] > 5.0 and travelled > 0.8 * 2.0 * result.ego[0, 3]  # it drives on (2 s simulated)
    # No road network, expert or intent: the same plan from a setup without the synthetic road network.
    alone = PdmClosedSimPlanner()
    alone.initialize(SimSetup(scenario.road_network.map, scenario.route_roadblock_ids, scenario.mission_goal))
    fresh = PdmClosedSimPlanner()
    fresh.initialize(SimSetup(scenario.road_network.map, scenario.route_roadblock_ids, scenario.mission_goal))
    scene = scene_at(result, scenario, 0)
    planner_input = SimInput(0, 0.0, scene, result.ego[0].copy())
    assert (
        alone.compute_trajectory(planner_input).poses.tobytes()
        == fresh.compute_trajectory(planner_input).poses.tobytes()
    )
    assert np.array_equal(alone.compute_trajectory(planner_input).poses[:1], result.plans[0].poses[:1])
