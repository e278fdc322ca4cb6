"""Latency of one planning step's network work: encode + 8 Euler steps, for K = 1 and K = 30 candidates.

Default (official-size) config with random weights, CPU, ``torch.set_num_threads(2)``, ``torch.inference_mode``;
median over ``--runs`` timed runs after ``--warmup`` untimed ones. The K = 30 rows use the default moderated
guidance (5 lateral offsets x 6 noises), independent and branching. Targets: K = 1 <= 100 ms, K = 30 <= 600 ms.

    .venv/bin/python benchmarks/network.py [--runs 9] [--warmup 3] [--threads 2] [--profile]

``--profile`` prints the torch.profiler operator table of one K = 30 step.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import Callable, List, Tuple, Union

import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.flow import GuidanceConfig, sample_candidates
from flowdrive_planner.model import FlowDriveNet


def random_features(
    generator: torch.Generator, agents: int = 24, statics: int = 3, lanes: int = 60
) -> FlowDriveFeatures:
    """One raw scene (batch 1) with ``agents`` / ``statics`` / ``lanes`` valid rows of plausible values."""

    def uniform(*shape: int, low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(*shape, generator=generator)

    ego = torch.zeros(1, 10)
    ego[:, 2], ego[:, 4] = 1.0, 8.0
    past = torch.zeros(1, 32, 21, 11)
    heading = uniform(1, agents, 1, low=-math.pi, high=math.pi)
    past[:, :agents, :, 0] = uniform(1, agents, 1, low=-40.0, high=40.0) + torch.linspace(-2.0, 0.0, 21)
    past[:, :agents, :, 1] = uniform(1, agents, 1, low=-20.0, high=20.0)
    past[:, :agents, :, 2], past[:, :agents, :, 3] = heading.cos(), heading.sin()
    past[:, :agents, :, 4] = uniform(1, agents, 1, low=0.0, high=10.0)
    past[:, :agents, :, 6:9] = torch.tensor([2.0, 4.5, 1.0])
    objects = torch.zeros(1, 5, 10)
    objects[:, :statics, 0] = uniform(1, statics, low=-30.0, high=30.0)
    objects[:, :statics, 2], objects[:, :statics, 4:6], objects[:, :statics, 8] = 1.0, 0.5, 1.0
    polylines = torch.zeros(1, 70, 20, 12)
    arc = torch.linspace(0.0, 40.0, 20)
    polylines[:, :lanes, :, 0] = uniform(1, lanes, 1, low=-50.0, high=10.0) + arc
    polylines[:, :lanes, :, 1] = uniform(1, lanes, 1, low=-30.0, high=30.0)
    polylines[:, :lanes, :-1, 2] = arc[1] - arc[0]
    polylines[:, :lanes, :, 5], polylines[:, :lanes, :, 7], polylines[:, :lanes, :, 11] = 1.75, -1.75, 1.0
    limit = torch.zeros(1, 70, 1)
    limit[:, :lanes] = 13.4
    route = torch.zeros(1, 70, 1, dtype=torch.int64)
    route[:, : lanes // 3] = 1
    return FlowDriveFeatures(
        ego,
        past,
        objects,
        polylines,
        limit,
        limit > 0,
        route,
        torch.zeros(1, 25, 20, 12),
        torch.zeros(1, 25, 1),
        torch.zeros(1, 25, 1, dtype=torch.bool),
    )


Case = Tuple[str, Callable[[], torch.Tensor]]


def cases(net: FlowDriveNet, features: FlowDriveFeatures) -> List[Case]:
    """The timed closures: encoding alone, then encoding + sampling the candidates (8 uniform Euler steps)."""

    def step(candidates: Union[int, GuidanceConfig], mode: str) -> Callable[[], torch.Tensor]:
        def run() -> torch.Tensor:
            generator = torch.Generator().manual_seed(0)
            context = net.encode(features)
            return sample_candidates(net, context, candidates, generator, mode=mode)  # type: ignore[arg-type]

        return run

    guidance = GuidanceConfig()
    return [
        ("encode only", lambda: net.encode(features).scene_tokens),
        ("K=1  (FlowDrive)", step(1, "independent")),
        ("K=30 (FlowDrive*, independent)", step(guidance, "independent")),
        ("K=30 (FlowDrive*, branching)", step(guidance, "branching")),
    ]


def median_ms(function: Callable[[], torch.Tensor], runs: int, warmup: int) -> Tuple[float, float, float]:
    """(median, min, max) wall time in ms of ``function`` under ``torch.inference_mode``."""
    times = []
    with torch.inference_mode():
        for _ in range(warmup):
            function()
        for _ in range(runs):
            start = time.perf_counter()
            function()
            times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times), min(times), max(times)


def profile(function: Callable[[], torch.Tensor], rows: int = 25) -> str:
    """torch.profiler CPU operator table (self time) of one call."""
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    with torch.inference_mode():
        function()
        with torch_profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
            function()
    return str(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=9, help="timed runs per case (>= 7)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed runs first")
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    parser.add_argument("--profile", action="store_true", help="also print the profiler table of one K=30 step")
    args = parser.parse_args()
    if args.runs < 7:
        parser.error("--runs: expected >= 7")
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    features = random_features(generator)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = FlowDriveNet().eval()
    print(
        f"FlowDriveNet default config, {net.num_parameters():,} parameters, random weights; torch "
        f"{torch.__version__}, {torch.get_num_threads()} threads, {args.runs} runs after {args.warmup} warm-up"
    )
    print(f"{'case: encode + 8 Euler steps':34s} {'median ms':>10s} {'min':>8s} {'max':>8s}")
    for name, function in cases(net, features):
        median, low, high = median_ms(function, args.runs, args.warmup)
        print(f"{name:34s} {median:10.1f} {low:8.1f} {high:8.1f}")
    if args.profile:
        print(profile(cases(net, features)[2][1]))


if __name__ == "__main__":
    main()
