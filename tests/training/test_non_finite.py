"""The message of a stopped step: the samples at fault first, else the micro-batches with a bad loss, else all."""

from __future__ import annotations

import math

import torch

from flowdrive_planner.training.dataset import TrainingBatch
from flowdrive_planner.training.non_finite import non_finite_message, non_finite_rows
from tests.training.helpers import arc_future, random_features


def _batch(first: int, size: int = 4) -> TrainingBatch:
    generator = torch.Generator().manual_seed(first)
    future = arc_future(size, torch.full((size,), 5.0), torch.zeros(size))
    indices = torch.arange(first, first + size)
    return TrainingBatch(random_features(size, generator), future, ("straight",) * size, indices)


def _source(index: int) -> str:
    return f"shard_{index // 10:05d}.npz[{index % 10}]"


def test_samples_with_non_finite_inputs_are_named_first() -> None:
    clean, dirty = _batch(0), _batch(10)
    dirty.features.lanes[2, 0, 0, 0] = float("inf")
    dirty.future[3, 5, 1] = float("nan")
    assert non_finite_rows(clean) == [] and non_finite_rows(dirty) == [2, 3]
    message = non_finite_message(7, math.nan, math.nan, [clean, dirty], [0.25, math.nan], _source, rank=1)
    assert message.startswith("training stopped at step 7: loss nan, gradient norm nan")
    assert message.endswith(
        "rank 1 micro-batch losses [0.25, nan], samples with non-finite features or future: "
        "shard_00001.npz[2] (sample 12), shard_00001.npz[3] (sample 13)"
    )


def test_finite_inputs_name_the_bad_micro_batch_or_else_the_whole_step() -> None:
    first, second = _batch(0), _batch(4)
    message = non_finite_message(2, math.inf, 3.0, [first, second], [0.5, math.inf], _source)
    assert message.endswith(
        "samples of the micro-batches with a non-finite loss: "
        + ", ".join(f"shard_00000.npz[{i}] (sample {i})" for i in range(4, 8))
    )
    message = non_finite_message(2, 0.5, math.nan, [first, second, _batch(8)], [0.5, 0.5, 0.5], _source)
    assert "gradient norm nan" in message and "samples of the step: shard_00000.npz[0] (sample 0)" in message
    assert message.endswith("shard_00000.npz[9] (sample 9), ... and 2 more")  # 12 samples, 10 shown
