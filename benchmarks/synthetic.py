"""Benchmarks of the embedded world (prints numbers; not a test).

1. Training samples generated per second (scenario generation + features + expert futures + .npz writing) with a
   process pool of ``--workers`` (default 2).
2. Wall time of one 15 s closed-loop simulation with the expert planner (log-replay agents), and of its scoring.
3. The scenario-type histogram of a 10,000-scenario draw.

Usage: ``python benchmarks/synthetic.py [--scenarios 48] [--workers 2] [--simulations 10]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import List

import numpy as np

from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import run_scenario
from flowdrive_planner.world.simulation.score import score_simulation
from flowdrive_planner.world.synthetic.export import ExportConfig, export_dataset, read_index
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES, generate_scenario, type_histogram


def bench_generation(scenarios: int, workers: int) -> None:
    """Samples per second of ``flowdrive generate`` on ``scenarios`` scenarios."""
    with tempfile.TemporaryDirectory() as folder:
        config = ExportConfig(num_scenarios=scenarios, first_seed=0, scenarios_per_shard=4, workers=workers)
        tic = time.perf_counter()
        index = read_index(export_dataset(Path(folder), config, progress=False))
        elapsed = time.perf_counter() - tic
    samples = int(index["num_samples"])  # type: ignore[call-overload]
    print(
        f"generation: {samples} samples from {scenarios} scenarios with {workers} workers in {elapsed:.1f} s "
        f"-> {samples / elapsed:.1f} samples/s (pool start-up included)"
    )


def bench_simulation(count: int) -> None:
    """Closed-loop wall time of the expert on ``count`` scenarios (one per type, cycling)."""
    simulate: List[float] = []
    scoring: List[float] = []
    values: List[float] = []
    for k in range(count):
        scenario = generate_scenario(10_000 + k, SCENARIO_TYPES[k % len(SCENARIO_TYPES)])
        tic = time.perf_counter()
        result = run_scenario(scenario, make_planner("expert", scenario))
        simulate.append(time.perf_counter() - tic)
        tic = time.perf_counter()
        values.append(score_simulation(result, scenario).score)
        scoring.append(time.perf_counter() - tic)
    print(
        f"simulation: 15 s scenario with the expert: mean {np.mean(simulate):.2f} s, max {np.max(simulate):.2f} s "
        f"(+ scoring mean {np.mean(scoring):.3f} s) over {count} scenarios; mean score {np.mean(values):.3f}"
    )


def show_histogram(draws: int) -> None:
    """Counts of each type over ``draws`` seeds."""
    counts = type_histogram(range(draws))
    ratio = max(counts.values()) / max(min(counts.values()), 1)
    print(f"type histogram over {draws} draws (most common / rarest = {ratio:.1f}):")
    for name, count in counts.items():
        print(f"  {name:58s} {count:5d}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=48)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--simulations", type=int, default=10)
    parser.add_argument("--draws", type=int, default=10_000)
    args = parser.parse_args()
    show_histogram(args.draws)
    bench_simulation(args.simulations)
    bench_generation(args.scenarios, args.workers)


if __name__ == "__main__":
    main()
