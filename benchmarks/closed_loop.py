"""CPU cost of closed-loop simulation per planner, with the FlowDrive core's stage breakdown (Markdown tables).

Every planner runs the first scenario of each of ``--types`` of ``--suite`` (the seeds ``flowdrive simulate`` uses)
for ``--steps`` steps of 0.1 s, all in this one process with ``--threads`` torch threads (``configure_process``:
threads and allocator, as in ``flowdrive simulate``). Scenario generation and scoring are not timed.

    PYTHONPATH=. .venv/bin/python benchmarks/closed_loop.py [--suite synthetic-val]
        [--types starting_left_turn,following_lane_with_lead,nudging_around_parked_vehicle] [--steps 150]
        [--planners flowdrive_star,flowdrive,pdm_closed,idm] [--threads 1] [--checkpoint model.pt]
        [--core default] [--core-set network_interval_steps=5]

Per planner: planner CPU seconds per simulated second (``time.process_time`` around its calls) and the whole loop's
(planner + scene building, tracking, agents; ``initialize`` included), the median and 95th percentile of its calls'
wall time over every step of every scenario, and the median of the rest of the step ("runner": the closed-loop step
minus the planner call). For flowdrive / flowdrive_star: the median wall time of every core stage
(``Plan.timings_ms``; a stage a step did not run counts 0 there, "–" when no step ran it) and the share of steps
that drove each candidate source (``Plan.chosen_source``: sampled, route copy, IDM proposal, brake plan, ...).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from typing import Dict, List, Mapping, Sequence

import numpy as np

from flowdrive_planner.cli.planner_arguments import add_planner_arguments, planner_options
from flowdrive_planner.cpu_runtime import configure_process
from flowdrive_planner.planning.stages import CORE_STAGES, stage_series
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, SimulationResult, run_scenario
from flowdrive_planner.world.simulation.flowdrive import FlowDriveSimPlanner
from flowdrive_planner.world.simulation.suite import load_suite
from flowdrive_planner.world.synthetic.scenario import STEP_S, Scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

DEFAULT_TYPES = "starting_left_turn,following_lane_with_lead,nudging_around_parked_vehicle"
DEFAULT_PLANNERS = "flowdrive_star,flowdrive,pdm_closed,idm"


class PlannerRuns:
    """What one planner's runs recorded: per step the planner's wall and CPU time, the step's wall time and the
    core's stage timings (FlowDrive only), and the whole loops' CPU time."""

    def __init__(self) -> None:
        self.planner_s: List[np.ndarray] = []
        self.planner_cpu_s: List[np.ndarray] = []
        self.step_s: List[np.ndarray] = []
        self.stages_ms: List[Mapping[str, float]] = []
        self.sources: Counter[str] = Counter()
        self.loop_cpu_s = 0.0

    def add(self, result: SimulationResult, loop_cpu_s: float) -> None:
        assert result.planner_cpu_time_s is not None and result.step_time_s is not None
        self.planner_s.append(result.planner_time_s)
        self.planner_cpu_s.append(result.planner_cpu_time_s)
        self.step_s.append(result.step_time_s)
        self.loop_cpu_s += loop_cpu_s

    def summary(self) -> Dict[str, float]:
        """Steps, CPU s per simulated s (planner, loop), step ms median / p95 and runner ms median."""
        planner_ms = np.concatenate(self.planner_s) * 1e3
        runner_ms = np.concatenate(self.step_s) * 1e3 - planner_ms
        simulated_s = planner_ms.size * STEP_S
        return {
            "steps": float(planner_ms.size),
            "planner_cpu": float(np.sum(np.concatenate(self.planner_cpu_s))) / simulated_s,
            "loop_cpu": self.loop_cpu_s / simulated_s,
            "median": float(np.median(planner_ms)),
            "p95": float(np.percentile(planner_ms, 95.0)),
            "runner": float(np.median(runner_ms)),
        }


def run_planner(name: str, scenarios: Sequence[Scenario], steps: int, options: Mapping[str, str]) -> PlannerRuns:
    """``name`` in closed loop on every scenario for ``steps`` steps (log-replay agents)."""
    runs = PlannerRuns()
    for scenario in scenarios:
        planner = make_planner(name, scenario, options)
        tic = time.process_time()
        result = run_scenario(scenario, planner, SimulationConfig(steps=steps))
        runs.add(result, time.process_time() - tic)
        if isinstance(planner, FlowDriveSimPlanner):
            runs.stages_ms += planner.stage_timings_ms
            runs.sources.update(planner.chosen_sources)
    return runs


def summary_table(results: Mapping[str, PlannerRuns], scenarios: int) -> List[str]:
    """Markdown rows: one per planner."""
    lines = [
        "| planner | scenarios | steps | planner CPU s / sim s | loop CPU s / sim s | step ms median | step ms p95 "
        "| runner ms median |",
        "|---" * 8 + "|",
    ]
    for name, runs in results.items():
        row = runs.summary()
        lines.append(
            f"| {name} | {scenarios} | {int(row['steps'])} | {row['planner_cpu']:.3f} | {row['loop_cpu']:.3f} "
            f"| {row['median']:.1f} | {row['p95']:.1f} | {row['runner']:.1f} |"
        )
    return lines


def stage_table(results: Mapping[str, PlannerRuns]) -> List[str]:
    """Markdown rows: the median [ms] of every core stage, ``total`` and the runner, one column per FlowDrive
    planner (empty when none ran)."""
    names = [name for name, runs in results.items() if runs.stages_ms]
    if not names:
        return []
    lines = ["| stage [median ms] | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    columns = {name: stage_series(results[name].stages_ms, (*CORE_STAGES, "total")) for name in names}
    ran = {name: {stage for step in results[name].stages_ms for stage in step} for name in names}
    for stage in (*CORE_STAGES, "total"):
        cells = [f"{np.median(columns[n][stage]):.1f}" if stage in ran[n] else "–" for n in names]
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    lines.append("| runner | " + " | ".join(f"{results[n].summary()['runner']:.1f}" for n in names) + " |")
    return lines


def source_table(results: Mapping[str, PlannerRuns]) -> List[str]:
    """Markdown rows: per FlowDrive planner, the share of steps that drove each candidate source."""
    names = [name for name, runs in results.items() if runs.sources]
    if not names:
        return []
    labels = sorted({label for name in names for label in results[name].sources})
    lines = ["| planner | steps | " + " | ".join(labels) + " |", "|---" * (len(labels) + 2) + "|"]
    for name in names:
        counts = results[name].sources
        total = sum(counts.values())
        cells = [f"{counts[label] / total:.1%}" for label in labels]
        lines.append(f"| {name} | {total} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="synthetic-val")
    parser.add_argument("--types", default=DEFAULT_TYPES, help="comma-separated scenario types (first case of each)")
    parser.add_argument("--steps", type=int, default=150, help="simulated steps of 0.1 s per scenario")
    parser.add_argument("--planners", default=DEFAULT_PLANNERS, help="comma-separated planner names")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of this process")
    add_planner_arguments(parser)  # --checkpoint, --core, --core-set, ... of the FlowDrive planners
    args = parser.parse_args()
    configure_process(args.threads)
    types = [name.strip() for name in args.types.split(",") if name.strip()]
    cases, _ = load_suite(args.suite, per_type=1, only_types=types)
    scenarios = [generate_scenario(case.seed, case.scenario_type) for case in cases]
    options = planner_options(args)
    results = {}
    for name in [name.strip() for name in args.planners.split(",") if name.strip()]:
        results[name] = run_planner(name, scenarios, args.steps, options)
    print(
        f"closed loop on {args.suite}: {', '.join(types)}; {args.steps} steps of {STEP_S:g} s each, non-reactive, "
        f"{args.threads} torch thread(s), one process; core {args.core} {' '.join(args.core_set)}".rstrip()
    )
    print("\n".join(summary_table(results, len(scenarios))))
    stages = stage_table(results)
    if stages:
        print("\nFlowDrive core stages per step (median over every step):")
        print("\n".join(stages))
        print("\nWhat the FlowDrive planners drove (share of steps):")
        print("\n".join(source_table(results)))


if __name__ == "__main__":
    main()
