"""DAgger rounds under one folder, as resumable stages (like :mod:`flowdrive_planner.training.ablation`).

Round ``r`` (0, 1, ...) has two stages:

1. **rollout**: the model before the round (the base model for round 0, else round ``r - 1``'s) drives the training
   scenarios of seeds ``first_seed + r * N ... first_seed + (r + 1) * N - 1`` in closed loop, with the expert in its
   shadow, and the relabelled states become ``ROOT/round_r/data`` (an export folder, :mod:`.rollout`);
2. **train**: that model is fine-tuned for ``steps_per_round`` optimizer steps on the base data plus the data of
   rounds ``0 ... r`` (``ROOT/round_r/mixture``, an index over their shards, :func:`combine_exports`), with the
   training configuration's balancing (cluster-based by default; the clusters are fitted on that mixture unless
   ``data.clusters_path`` is given). The run folder is ``ROOT/round_r`` (``model.pt``, ``checkpoints/``,
   ``losses.csv``, ``config.json``).

A stage whose output exists (``data/index.json``, ``model.pt``) is not redone; an interrupted rollout keeps its
finished shards and an interrupted training resumes from its newest checkpoint. ``ROOT/dagger.json`` records the
settings that shape the data; a later command on the same folder must agree with it (``rounds`` may grow).

The scenarios are training scenarios: every seed lies below the first seed of every evaluation suite.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, Literal, Optional

from flowdrive_planner.atomic_files import atomic_write_bytes
from flowdrive_planner.model.checkpoint import read_checkpoint
from flowdrive_planner.training.config import TrainingConfig
from flowdrive_planner.training.dagger.rollout import RolloutConfig, rollout_round
from flowdrive_planner.validation import check_int
from flowdrive_planner.weights import embedded_checkpoint
from flowdrive_planner.world.simulation.suite import lowest_suite_seed
from flowdrive_planner.world.synthetic.export import INDEX_NAME, combine_exports, read_index

__all__ = ["DaggerPlan", "DaggerStage", "rollout_stage", "train_stage"]

LOGGER = logging.getLogger(__name__)
DaggerStage = Literal["rollout", "train"]
RECORD_NAME = "dagger.json"
_RECORDED = ("data", "base_model", "first_seed", "scenarios_per_round", "rollout")


@dataclass(frozen=True)
class DaggerPlan:
    """What the DAgger rounds do (module docstring).

    Attributes:
        root: the DAgger folder.
        data: the base training data (an export folder, e.g. from ``flowdrive generate``).
        training: the fine-tuning configuration of every round; its ``data.path``, ``loop.output_dir``,
            ``loop.max_steps``, ``loop.init_checkpoint`` and ``model`` are set per round (the network is the base
            model's).
        rollout: how the learner drives and what is relabelled.
        base_model: the model of round 0's rollout and the first fine-tuning (None: the network shipped in the
            package).
        rounds: number of rounds.
        scenarios_per_round: N, new training scenarios per round.
        first_seed: seed of round 0's first scenario.
        steps_per_round: optimizer steps of each round's fine-tuning.
        workers: rollout worker processes.
    """

    root: Path
    data: Path
    training: TrainingConfig = field(default_factory=TrainingConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    base_model: Optional[Path] = None
    rounds: int = 3
    scenarios_per_round: int = 100
    first_seed: int = 100_000_000
    steps_per_round: int = 1000
    workers: int = 1

    def __post_init__(self) -> None:
        for name in ("rounds", "scenarios_per_round", "steps_per_round", "workers"):
            check_int(f"DaggerPlan.{name}", getattr(self, name), minimum=1)
        check_int("DaggerPlan.first_seed", self.first_seed, minimum=0)
        limit = lowest_suite_seed()
        end = self.first_seed + self.rounds * self.scenarios_per_round
        if end > limit:
            raise ValueError(
                f"DaggerPlan: the rounds' seeds [{self.first_seed}, {end}) reach the evaluation suites' seeds (from "
                f"{limit}); training scenarios must stay below {limit}: lower first_seed, rounds or "
                "scenarios_per_round"
            )

    @property
    def base_model_path(self) -> Path:
        """The base model file (the shipped network when ``base_model`` is None)."""
        return Path(self.base_model) if self.base_model is not None else embedded_checkpoint()

    def round_dir(self, round_index: int) -> Path:
        """``ROOT/round_r``: the round's data and its training run."""
        check_int("DaggerPlan.round", round_index, minimum=0, maximum=self.rounds - 1)
        return Path(self.root) / f"round_{round_index}"

    def round_seeds(self, round_index: int) -> range:
        """The scenario seeds of round ``r``."""
        self.round_dir(round_index)
        first = self.first_seed + round_index * self.scenarios_per_round
        return range(first, first + self.scenarios_per_round)

    def data_dir(self, round_index: int) -> Path:
        """The round's relabelled samples (an export folder)."""
        return self.round_dir(round_index) / "data"

    def model_path(self, round_index: int) -> Path:
        """The model fine-tuned in round ``r``."""
        return self.round_dir(round_index) / "model.pt"

    def model_before(self, round_index: int) -> Path:
        """The model that drives round ``r``'s rollout and starts its fine-tuning."""
        return self.base_model_path if round_index == 0 else self.model_path(round_index - 1)

    def missing_input(self, round_index: int, stage: DaggerStage) -> Optional[Path]:
        """The first input file that stage ``stage`` of round ``r`` still lacks, or None when it can run."""
        if stage == "rollout":
            needed = [self.model_before(round_index)]
        else:
            needed = [self.model_before(round_index)] + [self.data_dir(r) / INDEX_NAME for r in range(round_index + 1)]
        return next((path for path in needed if not path.is_file()), None)

    def round_config(self, round_index: int) -> TrainingConfig:
        """The fine-tuning configuration of round ``r`` (reads the network configuration of its start model)."""
        start = self.model_before(round_index)
        network = read_checkpoint(start, map_location="cpu").net.config
        data = replace(self.training.data, path=str(self.round_dir(round_index) / "mixture"))
        loop = replace(
            self.training.loop,
            output_dir=str(self.round_dir(round_index)),
            max_steps=self.steps_per_round,
            init_checkpoint=str(start),
        )
        return replace(self.training, data=data, model=network, loop=loop)

    def record(self) -> Dict[str, Any]:
        """The settings that shape the data (``ROOT/dagger.json``)."""
        return {
            "data": str(Path(self.data).resolve()),
            "base_model": str(self.base_model_path.resolve()),
            "first_seed": self.first_seed,
            "scenarios_per_round": self.scenarios_per_round,
            "rollout": json.loads(json.dumps(self.rollout.to_dict())),
        }


def check_record(plan: DaggerPlan) -> None:
    """Write ``ROOT/dagger.json`` the first time; afterwards the plan must agree with it.

    Raises:
        ValueError: a recorded setting differs (the message names it); use another folder for other settings.
    """
    path = Path(plan.root) / RECORD_NAME
    current = plan.record()
    if not path.is_file():
        atomic_write_bytes(path, (json.dumps(current, indent=2, sort_keys=True) + "\n").encode())
        return
    stored = json.loads(path.read_text())
    differ = [key for key in _RECORDED if stored.get(key) != current[key]]
    if differ:
        details = "; ".join(f"{key}: {stored.get(key)!r} there, {current[key]!r} now" for key in differ)
        raise ValueError(f"dagger: {path} was made with other settings ({details}); use another --root")


def _check_base_data(plan: DaggerPlan) -> Dict[str, Any]:
    """The base data's index; its features must be built like the rollouts' samples."""
    index = read_index(plan.data)
    expected = json.loads(json.dumps(asdict(plan.rollout.features)))
    if index["feature_config"] != expected:
        raise ValueError(
            f"dagger: the base data {plan.data} was built with feature_config {index['feature_config']}, the "
            f"rollouts build {expected}"
        )
    return index


def rollout_stage(plan: DaggerPlan, round_index: int, progress: bool = True) -> Path:
    """Round ``r``'s rollout (skipped when its ``data/index.json`` exists); returns that index."""
    check_record(plan)
    index = plan.data_dir(round_index) / INDEX_NAME
    if index.is_file():
        LOGGER.info("dagger: round %d already rolled out (%s)", round_index, index)
        return index
    missing = plan.missing_input(round_index, "rollout")
    if missing is not None:
        raise FileNotFoundError(f"dagger round {round_index}: {missing} not found; train round {round_index - 1} first")
    _check_base_data(plan)
    seeds = plan.round_seeds(round_index)
    meta = {"round": round_index, "seeds": [seeds.start, seeds.stop]}
    return rollout_round(
        plan.data_dir(round_index),
        plan.model_before(round_index),
        seeds.start,
        len(seeds),
        plan.rollout,
        plan.workers,
        progress,
        meta,
    )


def train_stage(plan: DaggerPlan, round_index: int) -> Path:
    """Round ``r``'s fine-tuning (skipped when its ``model.pt`` exists); returns that model file."""
    from flowdrive_planner.training.launch import run_training

    check_record(plan)
    model = plan.model_path(round_index)
    if model.is_file():
        LOGGER.info("dagger: round %d already trained (%s)", round_index, model)
        return model
    missing = plan.missing_input(round_index, "train")
    if missing is not None:
        raise FileNotFoundError(f"dagger round {round_index}: {missing} not found; run the rollouts up to it first")
    folder = plan.round_dir(round_index)
    base = _check_base_data(plan)
    LOGGER.info("dagger: round %d: %s base samples plus rounds 0-%d", round_index, base["num_samples"], round_index)
    combine_exports(folder / "mixture", [Path(plan.data)] + [plan.data_dir(r) for r in range(round_index + 1)])
    config = plan.round_config(round_index)
    (folder / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    tic = time.perf_counter()
    result = run_training(config)
    minutes = (time.perf_counter() - tic) / 60.0
    (folder / "train_time.json").write_text(json.dumps({"minutes": round(minutes, 2)}) + "\n")
    if result.model_path is None:
        raise RuntimeError(f"dagger round {round_index}: training stopped at step {result.step} without a model file")
    return Path(result.model_path)
