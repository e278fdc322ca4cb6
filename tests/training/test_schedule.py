"""Warm-up + cosine schedule: closed form, optimizer-step warm-up independent of accumulation, state round trip."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from flowdrive_planner.training.config import DataConfig, LoopConfig, OptimConfig, TrainingConfig
from flowdrive_planner.training.loss_log import read_loss_log
from flowdrive_planner.training.schedule import WarmupCosineSchedule, warmup_cosine_factor
from flowdrive_planner.training.trainer import Trainer
from tests.training.helpers import TINY


def test_factor_closed_form() -> None:
    assert [warmup_cosine_factor(s, 4, 12) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert warmup_cosine_factor(8, 4, 12) == pytest.approx(0.5)  # half-way through the cosine
    assert warmup_cosine_factor(6, 4, 12, min_ratio=0.2) == pytest.approx(0.2 + 0.8 * (1 + math.cos(math.pi / 4)) / 2)
    assert warmup_cosine_factor(12, 4, 12, min_ratio=0.1) == 0.1 and warmup_cosine_factor(50, 4, 12) == 0.0
    assert warmup_cosine_factor(0, 0, 10) == 1.0


def test_schedule_drives_the_optimizer_and_round_trips() -> None:
    parameter = torch.nn.Parameter(torch.zeros(1))
    optimizer = torch.optim.AdamW([parameter], lr=1e-3)
    schedule = WarmupCosineSchedule(optimizer, warmup_steps=2, total_steps=6)
    rates = []
    for _ in range(6):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        schedule.step()
    assert rates == pytest.approx([1e-3 * warmup_cosine_factor(s, 2, 6) for s in range(6)])
    other = WarmupCosineSchedule(torch.optim.AdamW([parameter], lr=1e-3), 2, 6)
    other.load_state_dict(schedule.state_dict())
    assert other.last_step == 6 and other.get_last_lr() == schedule.get_last_lr()
    with pytest.raises(ValueError, match="warmup_steps <= total_steps"):
        WarmupCosineSchedule(optimizer, 7, 6)


def test_warmup_counts_optimizer_steps_whatever_the_accumulation(exported_dataset: Path, tmp_path: Path) -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rates = {}
        for accum in (1, 3):
            loop = LoopConfig(
                output_dir=str(tmp_path / f"accum{accum}"),
                max_steps=5,
                batch_size=2,
                grad_accum_steps=accum,
                checkpoint_every=100,
                progress=False,
            )
            config = TrainingConfig(
                data=DataConfig(path=str(exported_dataset), balance="none"),
                model=TINY,
                optim=OptimConfig(lr=1e-3, warmup_steps=3),
                loop=loop,
            )
            Trainer(config).fit()
            rows = read_loss_log(tmp_path / f"accum{accum}" / "losses.csv")
            rates[accum] = [row["lr"] for row in rows]
            assert [row["samples"] for row in rows] == [2 * accum * s for s in range(1, 6)]
    finally:
        torch.set_num_threads(threads)
    assert rates[1] == rates[3] == pytest.approx([1e-3 * warmup_cosine_factor(s, 3, 5) for s in range(5)])
