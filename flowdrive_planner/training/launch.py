"""Launching a training run: ``flowdrive train`` (:mod:`flowdrive_planner.cli.train`) and
``python -m flowdrive_planner.training`` share :func:`add_train_arguments` and :func:`train_from_args`.

``flowdrive train --config config/training/small_cpu.yaml data.path=DATA loop.output_dir=RUN`` trains in one
process; under torchrun (``torchrun --nproc_per_node 8 -m flowdrive_planner.training --config ...``) every process
runs the same command and the process group comes from the environment.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

__all__ = ["TRAIN_DESCRIPTION", "add_train_arguments", "main", "run_training", "train_from_args"]

TRAIN_DESCRIPTION = (
    "Train with a YAML configuration (config/training/*.yaml) and key=value overrides, e.g. "
    "data.path=DATA loop.output_dir=RUN loop.max_steps=2000. Resumes from the newest checkpoint in "
    "loop.output_dir/checkpoints unless loop.resume=false."
)


def run_training(config: Any) -> Any:
    """Train with ``config`` (a :class:`~flowdrive_planner.training.config.TrainingConfig`): set the thread count,
    start the process group when launched by torchrun, fit, and return the
    :class:`~flowdrive_planner.training.trainer.TrainResult`."""
    import torch
    import torch.distributed as dist

    from flowdrive_planner.training.distributed import DistInfo, init_from_environment
    from flowdrive_planner.training.trainer import Trainer, resolve_device

    if config.loop.num_threads is not None:
        torch.set_num_threads(config.loop.num_threads)
    info = DistInfo.current()
    started = init_from_environment(resolve_device(config.loop.device, info.local_rank).type == "cuda")
    try:
        return Trainer(config).fit()
    finally:
        if started:
            dist.destroy_process_group()


def train_from_args(args: argparse.Namespace) -> int:
    """Load the configuration named by :func:`add_train_arguments`' options, train, print a summary; exit status."""
    from flowdrive_planner.training.config import load_training_config

    config = load_training_config(args.config, args.overrides)
    result = run_training(config)
    print(
        f"trained to step {result.step} (last loss {result.loss:.5f}); checkpoint {result.checkpoint}; "
        f"model {result.model_path}"
    )
    return 0


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE`` and the ``KEY=VALUE`` overrides of ``flowdrive train``."""
    parser.add_argument("--config", type=Path, default=None, help="YAML file (default: built-in defaults)")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="configuration overrides")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m flowdrive_planner.training [--config FILE] [KEY=VALUE ...]`` (the torchrun entry)."""
    parser = argparse.ArgumentParser(prog="python -m flowdrive_planner.training", description=TRAIN_DESCRIPTION)
    add_train_arguments(parser)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return train_from_args(parser.parse_args(argv))
    except (ValueError, OSError) as error:
        print(f"flowdrive train: error: {error}", file=sys.stderr)
        return 1
