"""Fuzz the planner's boundary: mutated scenes through the constructors, ``build_features``, the scorer and
``FlowDriveCore.plan`` in both modes; prints the count of each outcome per defect class and exits 1 on any escape.

    PYTHONPATH=. OMP_NUM_THREADS=1 python benchmarks/fuzz.py [--inputs 10000] [--seed 0] [--show 10]
        [--no-generated] [--classes nan_after_construction degenerate_lanes ...]

Input ``i`` takes one of a few base scenes (two hand-built roads and, unless ``--no-generated``, three generated
scenarios with junctions, lights and pedestrians), the defect class ``i mod 18`` (round robin over the classes of
``benchmarks/fuzz_cases.py``) and a variant of its mutation drawn from ``default_rng([seed, i])``, and runs the
chain; ``--classes`` restricts the round robin. Outcomes:

- ``refused``: the scene constructors raised the documented boundary ``ValueError``, naming the field
  (``EgoState.velocity: ...``);
- ``ok``: features and scores finite, both modes planned normally, no warning;
- ``fallback``: at least one mode returned a brake plan, with exactly one warning each;
- ``ESCAPE``: anything else: another exception (or a ``ValueError`` that names no field), non-finite features,
  scores or poses, a fallback without exactly one warning or a warning without fallback, a plan faster than
  ``2 * MAX_SPEED_MPS``, or a normal plan although the scene holds a non-finite value (a write after construction
  that got through).

The network is a tiny random-weight :class:`FlowDriveNet` (the plans are meaningless; the plumbing is what is
fuzzed), so 10,000 inputs take about 15 min on one CPU core. The table counts each outcome per class; under it
come the escapes (with their input index, to rerun one), the fallback reasons and the refused fields.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from fuzz_cases import CLASSES
from fuzz_scenes import Rng, base_scenes, build_scene, parts_of
from tqdm import tqdm

from flowdrive_planner.features import build_features
from flowdrive_planner.model import FlowDriveNet, ModelConfig
from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.planning.score import PdmCandidateScorer
from flowdrive_planner.scene import Scene
from flowdrive_planner.validation import MAX_SPEED_MPS

OUTCOMES = ("refused", "ok", "fallback", "ESCAPE")
FIELD_PREFIXES = (
    "EgoState.",
    "AgentTracks.",
    "StaticObjects.",
    "Lane[",
    "MapView.",
    "TrafficLights.",
    "Scene.",
    "VehicleParameters.",
)


# --- running one input --------------------------------------------------------------------------------------------
class _Counter(logging.Handler):
    """Counts the warnings logged by the package."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: List[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@dataclass
class Result:
    outcome: str
    detail: str = ""


def _finite_scene(scene: Scene) -> bool:
    arrays = [getattr(scene.ego, name) for name in ("time_s", "rear_axle", "velocity", "acceleration")]
    arrays += [scene.ego.steering_angle, scene.ego.yaw_rate, scene.agents.poses, scene.agents.velocities]
    arrays += [scene.agents.sizes, scene.static_objects.poses, scene.static_objects.sizes]
    arrays += [lane.centerline for lane in scene.map.lanes]
    arrays += list(scene.map.resampled(20)) if scene.map.lanes else []
    return all(bool(np.all(np.isfinite(np.asarray(array, dtype=np.float64)))) for array in arrays)


def _candidates(speed: float, horizon: int = 40, dt: float = 0.1) -> np.ndarray:
    """Five ego-frame candidates ``[5, T, 3]``: braking, keeping and speeding up, straight and shifted sideways."""
    times = np.arange(1, horizon + 1) * dt
    rows = []
    for factor, lateral in ((0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 1.5), (1.2, -1.5)):
        x = max(speed, 1.0) * factor * times
        y = lateral * np.clip(times / 2.0, 0.0, 1.0)
        rows.append(np.stack([x, y, np.zeros_like(x)], -1))
    return np.stack(rows)


class Fuzzer:
    """Runs inputs through the constructors, ``build_features``, the scorer and the core in both modes."""

    def __init__(self, bases: List[Tuple[str, Scene]], net: FlowDriveNet) -> None:
        self.bases = bases
        self.cores = {mode: FlowDriveCore(net, CoreConfig(mode=mode)) for mode in ("flowdrive", "flowdrive_star")}
        self.scorer = PdmCandidateScorer()
        self.handler = _Counter()
        self.dt = CoreConfig().dt_s

    def run(self, index: int, class_name: str, rng: Rng) -> Result:
        _, base = self.bases[int(rng.integers(len(self.bases)))]
        parts = parts_of(base)
        after = CLASSES[class_name](parts, rng)
        try:
            scene = build_scene(parts)
        except ValueError as error:
            message = str(error)
            if message.startswith(FIELD_PREFIXES) and ": expected " in message and "\n" not in message:
                return Result("refused", message.split(": expected ")[0])
            return Result("ESCAPE", f"construction: a ValueError naming no field: {message[:200]}")
        except Exception as error:
            return Result("ESCAPE", f"construction: {type(error).__name__}: {str(error)[:200]}")
        if after is not None:
            after(scene, parts)
        finite_input = _finite_scene(scene)
        try:
            features = build_features(scene)
        except Exception as error:
            return Result("ESCAPE", f"build_features: {type(error).__name__}: {str(error)[:200]}")
        for name in (item.name for item in dataclasses.fields(features)):
            value = getattr(features, name)
            if isinstance(value, torch.Tensor) and value.is_floating_point() and not bool(value.isfinite().all()):
                return Result("ESCAPE", f"build_features: non-finite {name}")
        try:
            outcome = self.scorer(scene, _candidates(scene.ego.speed), None, frozenset())
            scores = outcome.result.scores
        except Exception as error:
            return Result("ESCAPE", f"scorer: {type(error).__name__}: {str(error)[:200]}")
        if not (np.all(np.isfinite(scores)) and np.all((scores >= 0) & (scores <= 1))):
            return Result("ESCAPE", f"scorer: scores outside [0, 1]: {scores.tolist()}")
        fell_back = []
        for mode, core in self.cores.items():
            core.reset()
            self.handler.messages.clear()
            try:
                plan = core.plan(scene, torch.Generator().manual_seed(index))
            except Exception as error:
                return Result("ESCAPE", f"plan[{mode}]: {type(error).__name__}: {str(error)[:200]}")
            warnings = list(self.handler.messages)
            if not np.all(np.isfinite(plan.poses)):
                return Result("ESCAPE", f"plan[{mode}]: non-finite poses")
            steps = np.linalg.norm(np.diff(plan.poses[:, :2], axis=0), axis=-1) / self.dt
            if steps.max() > 2 * MAX_SPEED_MPS:
                return Result("ESCAPE", f"plan[{mode}]: a plan at {steps.max():.3g} m/s")
            if plan.fallback:
                if len(warnings) != 1:
                    return Result("ESCAPE", f"plan[{mode}]: fallback with {len(warnings)} warnings: {warnings[:3]}")
                fell_back.append(f"{mode}: {(plan.fallback_reason or '')[:80]}")
            else:
                if warnings:
                    return Result("ESCAPE", f"plan[{mode}]: normal plan with warnings: {warnings[:3]}")
                if not finite_input:
                    return Result("ESCAPE", f"plan[{mode}]: a normal plan from a scene holding non-finite values")
        return Result("fallback", "; ".join(fell_back)) if fell_back else Result("ok")


def small_network(seed: int = 0) -> FlowDriveNet:
    """A tiny random-weight network (the default feature layout, hidden size 32)."""
    config = ModelConfig(
        hidden_dim=32,
        num_heads=2,
        encoder_depth=1,
        decoder_depth=1,
        mixer_token_dim=16,
        mixer_channel_dim=32,
        time_frequency_dim=64,
        dropout=0.0,
        drop_path=0.0,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = FlowDriveNet(config)
    return net.eval()


def fuzz(
    inputs: int,
    seed: int = 0,
    generated: bool = True,
    progress: bool = True,
    classes: Optional[Sequence[str]] = None,
) -> Dict[str, Counter]:
    """Counts of each outcome per class (round robin over ``classes``, default all), plus the details under
    ``"_escapes"``, ``"_fallbacks"`` and ``"_refusals"``."""
    fuzzer = Fuzzer(base_scenes(generated), small_network(seed))
    package_logger = logging.getLogger("flowdrive_planner")
    package_logger.addHandler(fuzzer.handler)
    previous_propagate = package_logger.propagate
    package_logger.propagate = False  # the counted warnings are not printed
    names = list(classes or CLASSES)
    unknown = sorted(set(names) - set(CLASSES))
    if unknown:
        raise ValueError(f"classes: unknown {unknown}; expected a subset of {list(CLASSES)}")
    counts: Dict[str, Counter] = defaultdict(Counter)
    try:
        for index in tqdm(range(inputs), desc="fuzz", disable=not progress, mininterval=1.0):
            class_name = names[index % len(names)]
            rng = np.random.default_rng([seed, index])
            with np.errstate(all="ignore"):
                result = fuzzer.run(index, class_name, rng)
            counts[class_name][result.outcome] += 1
            if result.outcome == "ESCAPE":
                counts["_escapes"][f"{class_name} #{index}: {result.detail}"] += 1
            elif result.outcome == "fallback":
                counts["_fallbacks"][f"{class_name}: {_reason_kind(result.detail)}"] += 1
            elif result.outcome == "refused":
                counts["_refusals"][f"{class_name}: {result.detail}"] += 1
    finally:
        package_logger.removeHandler(fuzzer.handler)
        package_logger.propagate = previous_propagate
    return counts


def _reason_kind(detail: str) -> str:
    """The fallback reasons without numbers (for counting)."""
    return "".join("#" if char.isdigit() else char for char in detail)[:120]


def format_table(counts: Dict[str, Counter]) -> str:
    """The per-class table (markdown)."""
    lines = ["| class | " + " | ".join(OUTCOMES) + " | total |", "|---|" + "---:|" * (len(OUTCOMES) + 1)]
    totals: Counter = Counter()
    for name in CLASSES:
        if name not in counts:
            continue
        row = counts[name]
        totals.update(row)
        lines.append(f"| {name} | " + " | ".join(str(row[o]) for o in OUTCOMES) + f" | {sum(row.values())} |")
    lines.append("| **all** | " + " | ".join(str(totals[o]) for o in OUTCOMES) + f" | {sum(totals.values())} |")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--inputs", type=int, default=10000, help="number of mutated inputs (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the mutations and of the network")
    parser.add_argument("--no-generated", action="store_true", help="only the two hand-built base scenes")
    parser.add_argument("--show", type=int, default=10, help="escapes, fallback reasons and refusals listed")
    parser.add_argument("--classes", nargs="+", choices=list(CLASSES), help="only these defect classes")
    args = parser.parse_args(argv)
    if args.inputs < 1:
        parser.error(f"--inputs: expected a positive count, got {args.inputs}")
    torch.set_num_threads(1)
    counts = fuzz(args.inputs, args.seed, not args.no_generated, classes=args.classes)
    print(format_table(counts))
    for key, title in (("_escapes", "escapes"), ("_fallbacks", "fallback reasons"), ("_refusals", "refused fields")):
        entries = counts.get(key, Counter())
        if entries:
            print(f"\n{title} ({sum(entries.values())}, {len(entries)} kinds; the most frequent {args.show}):")
            for text, number in entries.most_common(args.show):
                print(f"  {number:5d}  {text}")
    escapes = sum(row["ESCAPE"] for name, row in counts.items() if not name.startswith("_"))
    print(f"\n{escapes} escapes in {args.inputs} inputs")
    return 1 if escapes else 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    sys.exit(main())
