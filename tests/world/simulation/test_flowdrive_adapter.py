"""FlowDriveCore behind the simulator interface (random official-format weights from the reference fixtures)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def test_flowdrive_runs_in_closed_loop(reference_dir: Path) -> None:
    scenario = generate_scenario(2, "following_lane_with_lead")
    options = {"checkpoint": str(reference_dir / "official_checkpoint_seed0.pth"), "checkpoint_format": "official"}
    planner = make_planner("flowdrive", scenario, options)
    result = run_scenario(scenario, planner, SimulationConfig(steps=2, record_plans=True))
    assert result.planner == "flowdrive" and np.all(np.isfinite(result.ego))
    plan = result.plans[0]
    assert np.allclose(plan.poses[0, :2], result.ego[0, :2], atol=1e-6)
    assert plan.time_s[0] == pytest.approx(0.0) and plan.poses.shape[1] == 3
    if plan.candidates is not None:  # global frame: near the ego
        assert np.linalg.norm(plan.candidates[:, 0, :2] - result.ego[0, :2], axis=-1).max() < 20.0


def test_without_a_checkpoint_flowdrive_uses_the_embedded_model() -> None:
    from flowdrive_planner.weights import embedded_checkpoint

    scenario = generate_scenario(2, "following_lane_with_lead")
    planner = make_planner("flowdrive", scenario)
    shipped = torch.load(embedded_checkpoint(), weights_only=True)["state_dict"]
    loaded = planner.core.net.state_dict()  # type: ignore[attr-defined]
    assert all(torch.equal(loaded[name], value) for name, value in shipped.items())
    with pytest.raises(ValueError, match="--checkpoint-format official needs --checkpoint"):
        make_planner("flowdrive", scenario, {"checkpoint_format": "official"})


def test_core_preset_and_overrides_reach_the_planner() -> None:
    from flowdrive_planner.world.simulation.flowdrive import FlowDriveSimPlanner

    scenario = generate_scenario(2, "following_lane_with_lead")
    options = {"core": "official", "core_set": json.dumps(["sampling.num_steps=4", "scorer.ttc_weight=1.5"])}
    planner = make_planner("flowdrive_star", scenario, options)
    assert isinstance(planner, FlowDriveSimPlanner)
    config = planner.core.config
    assert config.mode == "flowdrive_star" and config.sampling.num_steps == 4 and config.scorer.ttc_weight == 1.5
    with pytest.raises(ValueError, match="core_set expected a JSON list"):
        make_planner("flowdrive", scenario, {"core_set": json.dumps({"a": 1})})
