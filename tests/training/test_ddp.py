"""DDP: two CPU processes (gloo) that train on disjoint data keep bit-identical parameters (gradients are synced)."""

from __future__ import annotations

import os
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from flowdrive_planner.training.config import DataConfig, LoopConfig, OptimConfig, TrainingConfig
from flowdrive_planner.training.distributed import DistInfo
from flowdrive_planner.training.trainer import Trainer
from tests.training.helpers import TINY

WORLD = 2
STEPS = 3


def _worker(rank: int, data: str, folder: str) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{folder}/rendezvous", rank=rank, world_size=WORLD)
    try:
        config = TrainingConfig(
            data=DataConfig(path=data, balance="none"),
            model=TINY,
            optim=OptimConfig(warmup_steps=1),
            loop=LoopConfig(
                output_dir=f"{folder}/run",
                max_steps=STEPS,
                batch_size=2,
                grad_accum_steps=2,
                checkpoint_every=100,
                progress=False,
            ),
        )
        trainer = Trainer(config, info=DistInfo(rank, WORLD, rank))
        initial = {k: v.clone() for k, v in trainer.net.state_dict().items()}
        first_batch = trainer.sampler.rank_indices(0)[:4].tolist()
        trainer.fit()
        torch.save(
            {
                "state": trainer.net.state_dict(),
                "initial": initial,
                "ema": trainer.ema.shadow,
                "indices": first_batch,
                "loss": trainer.last_loss,
            },
            f"{folder}/rank{rank}.pt",
        )
    finally:
        dist.destroy_process_group()


def test_two_gloo_processes_end_with_identical_parameters(exported_dataset: Path, tmp_path: Path) -> None:
    os.environ.pop("WORLD_SIZE", None)
    mp.spawn(_worker, args=(str(exported_dataset), str(tmp_path)), nprocs=WORLD, join=True)
    results = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD)]
    assert not set(results[0]["indices"]) & set(results[1]["indices"])  # the ranks saw different samples
    assert results[0]["loss"] == results[1]["loss"]  # the logged loss is the mean over the ranks
    changed = 0
    for name, value in results[0]["state"].items():
        assert torch.equal(value, results[1]["state"][name]), name
        changed += int(not torch.equal(value, results[0]["initial"][name]))
    assert changed > 0.9 * len(results[0]["state"])  # training moved (nearly) every tensor
    for name, value in results[0]["ema"].items():
        assert torch.equal(value, results[1]["ema"][name]), name
    assert (tmp_path / "run" / "model.pt").is_file() and (tmp_path / "run" / "losses.csv").is_file()
