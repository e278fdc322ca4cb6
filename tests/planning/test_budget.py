"""The step-time budget guard: the state machine fed with known times, its settings, and the core sampling less."""

from __future__ import annotations

import logging
from typing import Any, Dict, List

import numpy as np
import pytest
import torch

from flowdrive_planner.features import FlowDriveFeatures
from flowdrive_planner.flow import GuidanceConfig
from flowdrive_planner.planning import (
    BudgetConfig,
    BudgetGuard,
    BudgetLevel,
    CoreConfig,
    FlowDriveCore,
    FlowSampler,
    SamplingConfig,
    degraded_sampling,
)

from .scenes import PUBLISHED, lead_vehicle_scene, small_net

LEVELS = (BudgetLevel(noises_per_offset=3), BudgetLevel(noises_per_offset=1), BudgetLevel(1, 4))


def guard(**values: Any) -> BudgetGuard:
    """A guard with a 1 s budget (trigger above 0.8 s, recovery below 0.5 s) and the default levels."""
    return BudgetGuard(BudgetConfig(**{"step_budget_s": 1.0, **values}))


def feed(budget_guard: BudgetGuard, times_s: List[float]) -> List[int]:
    """The level answered after each of ``times_s``."""
    return [budget_guard.update(step_s) for step_s in times_s]


def warnings_of(caplog: pytest.LogCaptureFixture) -> List[str]:
    return [record.getMessage() for record in caplog.records if record.levelno >= logging.WARNING]


# --- the state machine ----------------------------------------------------------------------------------------------
def test_the_guard_is_off_by_default() -> None:
    assert CoreConfig().budget == BudgetConfig() and BudgetConfig().step_budget_s is None
    assert not BudgetConfig().enabled and BudgetConfig().levels == LEVELS
    off = BudgetGuard()
    assert feed(off, [5.0, 100.0, 0.0]) == [0, 0, 0] and off.level == 0


def test_each_step_over_the_trigger_share_degrades_one_level_and_the_last_level_stays() -> None:
    # 0.8 s is not over 0.8 x 1 s; 0.6 s is neither over the trigger nor under the recovery share.
    assert feed(guard(), [0.79, 0.8, 0.81, 0.6, 2.0, 1.5, 9.0, 9.0]) == [0, 0, 1, 1, 2, 3, 3, 3]
    assert feed(guard(trigger_share=0.5, recover_share=0.25), [0.49, 0.51]) == [0, 1]


def test_calm_steps_in_a_row_step_back_up_one_level_at_a_time() -> None:
    recovering = guard(recover_after_steps=3)
    assert feed(recovering, [2.0, 2.0]) == [1, 2]
    # 0.6 s (not under 0.5 s) breaks the run of calm steps; a run of three steps up once, then counts again
    assert feed(recovering, [0.1, 0.4, 0.6, 0.1, 0.2]) == [2, 2, 2, 2, 2]
    assert feed(recovering, [0.3, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]) == [1, 1, 1, 0, 0, 0, 0]
    assert feed(recovering, [0.1, 0.9, 0.1, 0.1, 0.1]) == [0, 1, 1, 1, 0]  # an over-budget step resets the run too
    never = guard(recover_after_steps=0)
    assert feed(never, [2.0] + [0.0] * 50)[-1] == 1


def test_reset_goes_back_to_level_zero() -> None:
    budget_guard = guard()
    assert feed(budget_guard, [2.0, 2.0, 2.0]) == [1, 2, 3]
    budget_guard.reset()
    assert budget_guard.level == 0 and feed(budget_guard, [0.1, 2.0]) == [0, 1]


def test_the_first_degradation_is_warned_once_with_the_time_and_the_level(caplog: pytest.LogCaptureFixture) -> None:
    budget_guard = guard(recover_after_steps=1)
    with caplog.at_level(logging.DEBUG, logger="flowdrive_planner.planning.budget"):
        feed(budget_guard, [0.3, 1.234, 2.0, 0.1, 0.1, 3.0])
        budget_guard.reset()
        feed(budget_guard, [3.0])
    messages = warnings_of(caplog)
    assert len(messages) == 1, messages
    assert "1.234 s" in messages[0] and "over 0.8 of the 1 s budget" in messages[0]
    assert "level 1 of 3" in messages[0] and "noises_per_offset=3" in messages[0]
    debug = [record.getMessage() for record in caplog.records if record.levelno == logging.DEBUG]
    assert len(debug) == 5 and "level 0 of 3 (the configured sampling)" in debug[2]  # down, up, up, down, down


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"step_budget_s": -1.0}, r"BudgetConfig\.step_budget_s: expected null or a number > 0, got -1\.0"),
        ({"step_budget_s": 0.0}, r"BudgetConfig\.step_budget_s: expected null or a number > 0, got 0\.0"),
        ({"trigger_share": 0.0}, r"BudgetConfig\.trigger_share: expected a finite number in \(0, 1\], got 0\.0"),
        ({"trigger_share": 1.5}, r"BudgetConfig\.trigger_share: expected a finite number in \(0, 1\], got 1\.5"),
        ({"recover_share": 0.8}, r"BudgetConfig\.recover_share: expected a number below trigger_share, in \(0, 0\.8\)"),
        ({"recover_after_steps": -1}, r"BudgetConfig\.recover_after_steps: expected an int >= 0, got -1"),
        ({"levels": []}, r"BudgetConfig\.levels: expected at least one degradation level, got none"),
        ({"levels": [{}]}, r"levels\[0\]: expected a level more degraded than the one before \(the configured"),
        ({"levels": [{"noises_per_offset": 2}, {"noises_per_offset": 3}]}, r"levels\[1\]: expected a level more"),
        ({"levels": [{"num_steps": 4}, {"num_steps": 4}]}, r"levels\[1\]: expected a level more degraded"),
        ({"levels": [{"num_steps": 0}]}, r"BudgetLevel\.num_steps: expected a positive int, got 0"),
        ({"levels": [{"steps": 4}]}, r"CoreConfig\.budget\.levels\[0\]: unknown keys \['steps'\]"),
        ({"step_budget_s": "1 s"}, r"CoreConfig\.budget\.step_budget_s: expected"),
    ],
)
def test_invalid_settings_fail_with_a_clear_message(values: Dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CoreConfig.from_dict({"budget": values})


def test_a_negative_step_time_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"BudgetGuard\.update: step_s: expected a finite number >= 0, got -0\.1"):
        guard().update(-0.1)


def test_a_level_caps_the_candidates_and_the_euler_steps() -> None:
    config = SamplingConfig()
    assert degraded_sampling(config, LEVELS[0]).guidance.num_candidates == 15
    assert degraded_sampling(config, LEVELS[0]).num_steps == 8
    last = degraded_sampling(config, LEVELS[2])
    assert (last.guidance.num_candidates, last.num_steps) == (5, 4)
    assert last.guidance.lateral_offsets_m == config.guidance.lateral_offsets_m  # every lateral offset stays
    assert degraded_sampling(config, BudgetLevel(noises_per_offset=10, num_steps=20)) == config  # caps only
    stretched = SamplingConfig(num_steps=3, guidance=GuidanceConfig(longitudinal_factors=(1.0, 1.2, 0.8)))
    capped = degraded_sampling(stretched, BudgetLevel(2, 4))
    assert capped.guidance.longitudinal_factors == (1.0, 1.2) and capped.num_steps == 3  # the first factors kept


# --- the core -------------------------------------------------------------------------------------------------------
class CountingNet:
    """The small test network, recording the rows of every velocity call."""

    def __init__(self) -> None:
        self.inner = small_net()
        self.config = self.inner.config
        self.state_normalizer = self.inner.state_normalizer
        self.rows: List[int] = []

    def encode(self, features: FlowDriveFeatures) -> Any:
        return self.inner.encode(features)

    def velocity(self, x_t: torch.Tensor, t: torch.Tensor, context: Any) -> torch.Tensor:
        self.rows.append(int(x_t.shape[0]))
        return self.inner.velocity(x_t, t, context)

    def take_rows(self) -> List[int]:
        rows, self.rows = self.rows, []
        return rows


def test_a_degraded_step_samples_fewer_candidates_with_fewer_velocity_calls() -> None:
    scene = lead_vehicle_scene()
    net = CountingNet()
    # A 1000 s budget: the real steps never reach it, so only the times fed below move the level.
    budget = BudgetConfig(step_budget_s=1000.0, recover_after_steps=0)
    core = FlowDriveCore(net, CoreConfig.published(budget=budget))
    full = core.plan(scene, torch.Generator().manual_seed(3))
    assert full.budget_level == 0 and full.num_candidates == 30 and net.take_rows() == [30] * 8
    reference = FlowDriveCore(small_net(), PUBLISHED).plan(scene, torch.Generator().manual_seed(3))  # the guard off
    np.testing.assert_array_equal(full.poses, reference.poses)  # level 0 is the configured sampling, bit for bit
    np.testing.assert_array_equal(full.candidates, reference.candidates)  # type: ignore[arg-type]
    expected = [(1, 15, [15] * 8), (2, 5, [5] * 8), (3, 5, [5] * 4)]
    for level, count, rows in expected:
        assert core.budget.update(1000.0) == level
        plan = core.plan(scene, torch.Generator().manual_seed(3))
        assert not plan.fallback and plan.budget_level == level and net.take_rows() == rows
        assert plan.candidates is not None and plan.candidates.shape == (count, 40, 3)
        assert plan.scores is not None and plan.scores.shape == (count,)
    core.reset()
    assert core.plan(scene).num_candidates == 30 and net.take_rows() == [30] * 8


def test_plan_feeds_its_step_time_to_the_guard(caplog: pytest.LogCaptureFixture) -> None:
    net = CountingNet()
    # Every real step takes more than 0.8 ns: each step degrades the next. FlowDrive (K = 1) keeps its one
    # sample at the first two levels and halves the Euler steps at the last.
    config = CoreConfig(mode="flowdrive", budget=BudgetConfig(step_budget_s=1e-9, recover_after_steps=0))
    core = FlowDriveCore(net, config)
    with caplog.at_level(logging.WARNING):
        plans = [core.plan(lead_vehicle_scene()) for _ in range(5)]
    assert [plan.budget_level for plan in plans] == [0, 1, 2, 3, 3] and core.budget.level == 3
    assert net.take_rows() == [1] * (8 + 8 + 8 + 4 + 4)
    assert all(plan.num_candidates == 1 for plan in plans)
    messages = warnings_of(caplog)
    assert len(messages) == 1 and "next steps at level 1 of 3" in messages[0], messages


def test_the_guard_needs_a_flow_sampler() -> None:
    budget = BudgetConfig(step_budget_s=1.0)
    with pytest.raises(ValueError, match=r"CoreConfig\.budget: the budget guard degrades a FlowSampler's settings"):
        FlowDriveCore(small_net(), CoreConfig.published(budget=budget), sampler=lambda net, context, generator: context)
    custom = FlowSampler("flowdrive_star", SamplingConfig(num_steps=2))
    core = FlowDriveCore(small_net(), CoreConfig.published(budget=budget), sampler=custom)
    for _ in range(3):
        core.budget.update(1.0)
    net = CountingNet()
    core.net = net
    assert core.plan(lead_vehicle_scene()).num_candidates == 5 and net.take_rows() == [5, 5]  # 2 steps: below the cap
