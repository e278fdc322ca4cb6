"""Training throughput (samples/s) of the real training loop: data loading, augmentation, flow-matching loss,
backward, clipping, AdamW, schedule and EMA, on the CPU.

For each configuration (``paper``: the official network, ``small_cpu``: ``config/training/small_cpu.yaml``'s network)
a :class:`~flowdrive_planner.training.trainer.Trainer` with batch ``--batch`` (default 64), cluster balancing and
augmentation runs ``--warmup`` untimed optimizer steps, then ``--steps`` timed ones; the DataLoader alone (the same
batches, no training) is timed separately. Data: ``--data`` (an export folder) or a fresh export of ``--scenarios``
embedded-world scenarios in a temporary folder.

    .venv/bin/python benchmarks/training.py [--configs paper small_cpu] [--batch 64] [--steps 5] [--warmup 1]
                                            [--threads 2] [--workers 0] [--data DIR] [--scenarios 6]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Tuple

import torch

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.training.config import TrainingConfig, load_training_config
from flowdrive_planner.training.trainer import Trainer
from flowdrive_planner.world.synthetic.export import ExportConfig, export_dataset

CONFIGS = Path(__file__).resolve().parents[1] / "config" / "training"


def configuration(name: str, data: Path, output: Path, batch: int, workers: int) -> TrainingConfig:
    """The named configuration with the benchmark's data, batch, workers and no checkpoints."""
    config = load_training_config(CONFIGS / f"{name}.yaml")
    loop = replace(
        config.loop,
        output_dir=str(output),
        batch_size=batch,
        max_steps=10**6,
        checkpoint_every=10**6,
        grad_accum_steps=1,
        progress=False,
        resume=False,
        device="cpu",
    )
    data_config = replace(config.data, path=str(data), num_workers=workers)
    return replace(config, loop=loop, data=data_config)


def measure(config: TrainingConfig, steps: int, warmup: int) -> Tuple[float, float, int]:
    """(training samples/s, DataLoader-only samples/s, parameters)."""
    trainer = Trainer(config)
    trainer.fit(until_step=warmup)
    start = time.perf_counter()
    trainer.fit(until_step=warmup + steps)
    train_rate = steps * config.loop.batch_size / (time.perf_counter() - start)
    start = time.perf_counter()
    for _ in range(steps):
        trainer._next_batch()
    load_rate = steps * config.loop.batch_size / (time.perf_counter() - start)
    return train_rate, load_rate, trainer.net.num_parameters()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", nargs="+", default=["paper", "small_cpu"], help="config/training/<name>.yaml")
    parser.add_argument("--batch", type=int, default=64, help="samples per optimizer step")
    parser.add_argument("--steps", type=int, default=5, help="timed optimizer steps")
    parser.add_argument("--warmup", type=int, default=1, help="untimed optimizer steps first")
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    parser.add_argument("--workers", type=int, default=0, help="DataLoader worker processes")
    parser.add_argument("--data", type=Path, default=None, help="export folder (default: a fresh small export)")
    parser.add_argument("--scenarios", type=int, default=6, help="scenarios of the fresh export")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as folder:
        data = args.data
        if data is None:
            data = Path(folder) / "data"
            export_dataset(data, ExportConfig(num_scenarios=args.scenarios, scenarios_per_shard=2), progress=False)
        print(
            f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch {args.batch}, {args.workers} "
            f"loader workers, {args.steps} timed steps after {args.warmup} warm-up; data {data}"
        )
        print(f"{'config':10s} {'parameters':>11s} {'train samples/s':>16s} {'s/step':>8s} {'loader samples/s':>17s}")
        for name in args.configs:
            config = configuration(name, data, Path(folder) / f"run_{name}", args.batch, args.workers)
            train_rate, load_rate, parameters = measure(config, args.steps, args.warmup)
            default = " (official)" if config.model == ModelConfig() else ""
            print(
                f"{name:10s} {parameters:11,d} {train_rate:16.1f} {args.batch / train_rate:8.2f} "
                f"{load_rate:17.1f}{default}"
            )


if __name__ == "__main__":
    main()
