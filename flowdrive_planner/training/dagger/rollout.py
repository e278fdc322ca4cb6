"""One DAgger round's rollouts: the learner drives each scenario in closed loop with a shadow expert
(:class:`~.relabel.ShadowExpertPlanner`), and the relabelled states are written as an export folder (the format of
:mod:`flowdrive_planner.world.synthetic.export`: ``shard_*.npz`` + ``index.json``), which the trainer reads like
any other.

Shard ``k`` holds the scenarios of seeds ``first_seed + k * scenarios_per_shard ...``, is computed on its own (in a
worker process when ``workers > 1``) and is written atomically, so an interrupted round keeps its finished shards
and a rerun computes only the missing ones; ``index.json`` comes last and marks the round's data as complete.

Each rollout is also scored like a suite scenario (the nuPlan closed-loop score of the learner's drive). The scores
of shard ``k`` go to ``shard_k.scores.json`` (token -> [scenario type, score]), written just before the shard, and
the index summarises them under ``dagger.learner_score``: the learner's closed-loop score on the round's own
training scenarios, one number per round at no extra simulation.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from tqdm import tqdm

from flowdrive_planner.atomic_files import atomic_write_bytes
from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.cpu_runtime import DEFAULT_THREADS, configure_process
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.planning.candidates import PLANNER_MODES, PlannerMode
from flowdrive_planner.training.dagger.relabel import ShadowExpertPlanner
from flowdrive_planner.training.npz import open_npz
from flowdrive_planner.validation import check_int, check_positive
from flowdrive_planner.world.simulation.baselines import ExpertSimPlanner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.flowdrive import flowdrive_planner
from flowdrive_planner.world.simulation.score import score_simulation
from flowdrive_planner.world.synthetic.export import (
    INDEX_NAME,
    append_sample,
    count_types,
    shard_entry,
    stack_samples,
    write_index,
    write_npz,
)
from flowdrive_planner.world.synthetic.scenario import STEP_S, Scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

__all__ = ["RolloutConfig", "learner_score", "record_iterations", "rollout_round", "rollout_scenario", "scores_path"]

LOGGER = logging.getLogger(__name__)


@dataclass(frozen=True)
class RolloutConfig:
    """How the learner drives in a round and which states are relabelled.

    Attributes:
        mode: the learner, ``flowdrive`` (one sample, no scoring) or ``flowdrive_star`` (30 guided candidates,
            scored).
        planner_seed: sampling-noise seed of the learner (as ``flowdrive simulate --planner-seed``).
        record_stride_s: spacing [s] of the relabelled states, a multiple of 0.1 s; the first is one stride after
            scenario time 0 (the learner has driven by then), the last before the simulation's end.
        simulation: the closed-loop settings (steps, log-replay or IDM agents, tracker).
        scenarios_per_shard: scenarios per ``.npz`` shard (the unit of parallel work and of resuming).
        features: feature settings of the samples (those of the base training data).
    """

    mode: PlannerMode = "flowdrive_star"
    planner_seed: int = 0
    record_stride_s: float = 1.0
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    scenarios_per_shard: int = 4
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        check_types(self)
        if self.mode not in PLANNER_MODES:
            raise ValueError(f"RolloutConfig.mode: expected one of {list(PLANNER_MODES)}, got {self.mode!r}")
        check_int("RolloutConfig.planner_seed", self.planner_seed, minimum=0)
        check_int("RolloutConfig.scenarios_per_shard", self.scenarios_per_shard, minimum=1)
        check_positive("RolloutConfig.record_stride_s", self.record_stride_s)
        record_iterations(self)  # a stride that fits the step and the simulation

    def to_dict(self) -> Dict[str, Any]:
        """Plain nested mapping (for the round's record)."""
        return asdict(self)


def record_iterations(config: RolloutConfig) -> List[int]:
    """The simulation steps whose states are relabelled: every stride from one stride on, before the last step.

    Raises:
        ValueError: the stride is not a multiple of the 0.1 s step, or no step qualifies.
    """
    stride = round(config.record_stride_s / STEP_S)
    if stride < 1 or abs(stride * STEP_S - config.record_stride_s) > 1e-9:
        raise ValueError(
            f"RolloutConfig.record_stride_s: expected a multiple of the {STEP_S} s step, got {config.record_stride_s}"
        )
    steps = list(range(stride, config.simulation.steps, stride))
    if not steps:
        raise ValueError(
            f"RolloutConfig: no state to relabel; the simulation's {config.simulation.steps} steps end before the "
            f"first recorded step {stride} (record_stride_s {config.record_stride_s})"
        )
    return steps


def rollout_scenario(
    scenario: Scenario, model: Path, config: RolloutConfig
) -> Tuple[Dict[str, List[np.ndarray]], float]:
    """Drive ``scenario`` with the learner of ``model`` (a checkpoint file) and the expert in its shadow; the
    relabelled samples as per-key lists (:func:`~flowdrive_planner.world.synthetic.export.append_sample`) and the
    closed-loop score of the learner's drive (``score_simulation``, as in the suites)."""
    learner = flowdrive_planner(config.mode, {"checkpoint": str(model), "seed": str(config.planner_seed)})
    planner = ShadowExpertPlanner(
        learner, ExpertSimPlanner(scenario.intent), record_iterations(config), config.features
    )
    result = run_scenario(scenario, planner, config.simulation)
    columns: Dict[str, List[np.ndarray]] = {}
    for sample in planner.samples:
        frame = scenario.start_index + sample.iteration
        append_sample(columns, sample.features, sample.future, scenario.scenario_type, scenario.token, frame)
    return columns, score_simulation(result, scenario).score


ShardScores = Dict[str, Tuple[str, float]]
"""Token -> (scenario type, the learner's closed-loop score) of one shard's rollouts."""


def _rollout_shard(task: Tuple[int, int, str, RolloutConfig]) -> Tuple[Dict[str, np.ndarray], int, ShardScores]:
    """Stacked samples and scores of the scenarios of seeds ``[first, first + count)`` (a picklable pool task)."""
    first, count, model, config = task
    columns: Dict[str, List[np.ndarray]] = {}
    scores: ShardScores = {}
    for seed in range(first, first + count):
        scenario = generate_scenario(seed)
        samples, score = rollout_scenario(scenario, Path(model), config)
        for key, values in samples.items():
            columns.setdefault(key, []).extend(values)
        scores[scenario.token] = (scenario.scenario_type, float(score))
    return stack_samples(columns), count, scores


def scores_path(shard: Path) -> Path:
    """The learner-score file of a rollout shard: ``shard_k.npz`` -> ``shard_k.scores.json``."""
    return shard.with_name(shard.name[: -len(".npz")] + ".scores.json")


def learner_score(shards: Sequence[Path]) -> Optional[Dict[str, object]]:
    """The learner's closed-loop score over the rollouts of ``shards`` that have a score file: ``mean``,
    ``scenarios`` (how many were scored; shards written before scores were kept have none) and the mean per
    scenario type (``types``); None when no shard has one.

    Raises:
        ValueError: a score file that is not a token -> [type, score] mapping.
    """
    scores: ShardScores = {}
    for shard in shards:
        path = scores_path(shard)
        if not path.is_file():
            continue
        entries = json.loads(path.read_text())
        if not isinstance(entries, dict) or not all(isinstance(v, list) and len(v) == 2 for v in entries.values()):
            raise ValueError(f"{path}: expected a mapping token -> [scenario type, score]")
        scores.update({token: (str(kind), float(value)) for token, (kind, value) in entries.items()})
    if not scores:
        return None
    by_type: Dict[str, List[float]] = {}
    for kind, value in scores.values():
        by_type.setdefault(kind, []).append(value)
    values = [value for _, value in scores.values()]
    return {
        "mean": float(np.mean(values)),
        "scenarios": len(values),
        "types": {kind: float(np.mean(v)) for kind, v in sorted(by_type.items())},
    }


def _configure_worker(threads: int) -> None:
    configure_process(threads)


def rollout_round(
    output: Path,
    model: Path,
    first_seed: int,
    num_scenarios: int,
    config: RolloutConfig,
    workers: int = 1,
    progress: bool = True,
    meta: Optional[Mapping[str, object]] = None,
) -> Path:
    """Roll out the learner of ``model`` on the scenarios of seeds ``[first_seed, first_seed + num_scenarios)``
    into the export folder ``output``; returns its ``index.json``. An existing index means the round is done
    (nothing is redone); existing shards are kept. ``meta`` goes into the index under ``dagger``."""
    output = Path(output)
    index = output / INDEX_NAME
    if index.is_file():
        LOGGER.info("dagger: %s exists, rollout skipped", index)
        return index
    check_int("rollout_round.num_scenarios", num_scenarios, minimum=1)
    check_int("rollout_round.workers", workers, minimum=1)
    output.mkdir(parents=True, exist_ok=True)
    per_shard = config.scenarios_per_shard
    tasks = [
        (first_seed + start, min(per_shard, num_scenarios - start), str(model), config)
        for start in range(0, num_scenarios, per_shard)
    ]
    names = [f"shard_{k:05d}.npz" for k in range(len(tasks))]
    pending = [k for k, name in enumerate(names) if not (output / name).is_file()]
    done = sum(tasks[k][1] for k in range(len(tasks)) if k not in pending)
    bar = tqdm(total=num_scenarios, initial=done, unit="scenario", disable=not progress, desc="dagger rollout")
    pool = None
    threads = None
    if workers > 1 and len(pending) > 1:
        pool = get_context("spawn").Pool(min(workers, len(pending)), _configure_worker, (DEFAULT_THREADS,))
    else:
        import torch

        threads = torch.get_num_threads()
        configure_process(DEFAULT_THREADS)
    try:
        jobs = [tasks[k] for k in pending]
        results: Iterator[Tuple[Dict[str, np.ndarray], int, ShardScores]] = (
            pool.imap(_rollout_shard, jobs) if pool is not None else map(_rollout_shard, jobs)
        )
        for k, (arrays, count, scores) in zip(pending, results):
            # the scores first: a shard on disk always has its score file
            text = json.dumps({token: list(entry) for token, entry in scores.items()}, indent=1) + "\n"
            atomic_write_bytes(scores_path(output / names[k]), text.encode())
            write_npz(output / names[k], arrays)
            bar.update(count)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
    shards: List[Dict[str, object]] = []
    type_counts: Dict[str, int] = {}
    for (first, count, _, _), name in zip(tasks, names):
        arrays = open_npz(output / name)
        count_types(np.asarray(arrays["scenario_type"]), type_counts)
        shards.append(shard_entry(name, arrays, first, count))
    recorded = record_iterations(config)
    header: Dict[str, object] = {
        "num_scenarios": num_scenarios,
        "first_seed": first_seed,
        "instants": {
            "first_s": round(recorded[0] * STEP_S, 6),
            "last_s": round(recorded[-1] * STEP_S, 6),
            "stride_s": config.record_stride_s,
        },
        "feature_config": asdict(config.features),
        "dagger": {
            **dict(meta or {}),
            "model": str(model),
            "rollout": config.to_dict(),
            "learner_score": learner_score([output / name for name in names]),
        },
    }
    path = write_index(output, shards, type_counts, header)
    LOGGER.info("dagger: %d scenarios relabelled into %s", num_scenarios, output)
    return path
