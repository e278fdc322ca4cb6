""":class:`Trainer`: flow-matching training of :class:`FlowDriveNet` (single process or torchrun DDP), resumable.

One optimizer step: ``grad_accum_steps`` micro-batches of ``batch_size`` samples per process, each augmented
(:mod:`.augmentation`), its future normalized to (x, y, cos, sin), and the flow-matching loss computed **through the
DDP-wrapped module's forward** (so gradients are all-reduced; the official code bypassed DDP); then global gradient
clipping, AdamW, the warm-up + cosine schedule and the EMA update.

Random streams, all per rank and all checkpointed: the flow/augmentation generator and the dropout stream
(:class:`~flowdrive_planner.training.rank_streams.RankStreams`). The model initialisation and the sampler use the
shared seed.

Run folder (``loop.output_dir``): ``checkpoints/step_*.pt`` (every ``checkpoint_every`` steps and at the end; the
last ``keep_last`` kept), ``losses.csv``, ``clusters.npz`` (when fitted here) and ``model.pt`` (the EMA weights,
a plain :func:`~flowdrive_planner.model.checkpoint.save_checkpoint` file, written when ``max_steps`` is reached).
With ``resume`` the newest checkpoint restores the model, EMA, optimizer, schedule, sampler position (epoch and
batch) and every rank's random streams, so a resumed run repeats the uninterrupted one's losses; ``losses.csv`` is
cut back to the step the run starts from (0 without a checkpoint), and temporary files of killed writes are removed.
Without a checkpoint, ``loop.init_checkpoint`` (a model file) gives the starting weights (fine-tuning; the EMA
starts from them too).

A non-finite loss or gradient norm stops the run before the optimizer step with a
:class:`~flowdrive_planner.training.non_finite.NonFiniteTrainingError` naming the step and the batch's samples.

"""

from __future__ import annotations

import logging
import math
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader
from tqdm import tqdm

from flowdrive_planner.atomic_files import remove_stale_temporaries
from flowdrive_planner.flow.loss import flow_matching_terms
from flowdrive_planner.model.checkpoint import read_checkpoint, save_checkpoint
from flowdrive_planner.model.ema import EMA
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.training.augmentation import augment
from flowdrive_planner.training.balancing import ClusterModel, fit_clusters, future_descriptors, sample_weights
from flowdrive_planner.training.checkpoints import checkpoint_path, latest_checkpoint, prune_checkpoints
from flowdrive_planner.training.config import TrainingConfig
from flowdrive_planner.training.dataset import TrainingBatch, TrainingDataset, collate_samples, open_dataset
from flowdrive_planner.training.distributed import DistInfo, all_gather_objects, barrier, mean_across_ranks
from flowdrive_planner.training.init_weights import load_initial_weights
from flowdrive_planner.training.loss_log import LossLog
from flowdrive_planner.training.non_finite import NonFiniteTrainingError, non_finite_message
from flowdrive_planner.training.rank_streams import RankStreams
from flowdrive_planner.training.sampler import BalancedSampler
from flowdrive_planner.training.schedule import WarmupCosineSchedule
from flowdrive_planner.training.worker_errors import worker_error

__all__ = ["TrainResult", "Trainer", "future_to_state", "resolve_device"]

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainResult:
    """What :meth:`Trainer.fit` reached: optimizer ``step``, the last logged ``loss``, the newest checkpoint and
    the EMA model file (None until ``max_steps``)."""

    step: int
    loss: float
    checkpoint: Optional[Path]
    model_path: Optional[Path]


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto``: ``cuda:local_rank`` if CUDA is available, else CPU; ``cuda`` is ``cuda:local_rank``."""
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if name in ("auto", "cuda"):
        return torch.device("cuda", local_rank)
    raise ValueError(f"device: expected auto, cpu or cuda, got {name!r}")


def future_to_state(future: torch.Tensor) -> torch.Tensor:
    """``[B, T, 3]`` (x, y, heading) -> ``[B, T, 4]`` (x, y, cos, sin), raw units."""
    return torch.cat([future[..., :2], torch.cos(future[..., 2:3]), torch.sin(future[..., 2:3])], dim=-1)


class Trainer:
    """Trains a :class:`FlowDriveNet` of ``config.model``, fresh or from ``loop.init_checkpoint`` (module docstring).

    Args:
        config: the run's configuration.
        dataset: the training data (default: ``open_dataset(config.data.path)``).
        info: this process's rank (default: from the process group / torchrun variables). With ``world_size > 1``
            the process group must be initialised.
    """

    def __init__(
        self, config: TrainingConfig, dataset: Optional[TrainingDataset] = None, info: Optional[DistInfo] = None
    ) -> None:
        self.config = config
        self.info = info if info is not None else DistInfo.current()
        loop = config.loop
        self.device = resolve_device(loop.device, self.info.local_rank)
        self.output = Path(loop.output_dir)
        self.checkpoint_dir = self.output / "checkpoints"
        if dataset is None:
            if not config.data.path:
                raise ValueError("TrainingConfig.data.path: expected a dataset path, got an empty string")
            dataset = open_dataset(config.data.path, config.data.max_open_shards)
        self.dataset = dataset
        self.sampler = BalancedSampler(
            len(dataset), self._sample_weights(), seed=loop.seed, rank=self.info.rank, world_size=self.info.world_size
        )
        self.batches_per_epoch = self.sampler.per_rank // loop.batch_size
        if self.batches_per_epoch < 1:
            raise ValueError(
                f"LoopConfig.batch_size: expected <= {self.sampler.per_rank} samples per rank and epoch "
                f"({len(dataset)} samples, {self.info.world_size} ranks), got {loop.batch_size}"
            )
        workers = config.data.num_workers
        self.loader = DataLoader(
            dataset,
            batch_size=loop.batch_size,
            sampler=self.sampler,
            num_workers=workers,
            collate_fn=collate_samples,
            drop_last=True,
            persistent_workers=workers > 0,
            pin_memory=self.device.type == "cuda",
            generator=torch.Generator().manual_seed(loop.seed),
        )
        with torch.random.fork_rng(devices=[]):  # the same initial weights on every rank, global RNG untouched
            torch.manual_seed(loop.seed)
            net = FlowDriveNet(config.model)
        if loop.init_checkpoint:
            load_initial_weights(net, Path(loop.init_checkpoint))
        self.net = net.to(self.device)
        self.model: torch.nn.Module = self.net
        if self.info.distributed:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.model = DistributedDataParallel(self.net, device_ids=ids)
        optim = config.optim
        self.optimizer = torch.optim.AdamW(
            self.net.parameters(),
            lr=optim.lr,
            betas=tuple(optim.betas),  # type: ignore[arg-type]
            eps=optim.eps,
            weight_decay=optim.weight_decay,
        )
        self.schedule = WarmupCosineSchedule(
            self.optimizer, min(optim.warmup_steps, loop.max_steps), loop.max_steps, optim.min_lr_ratio
        )
        self.ema = EMA(self.net, max_decay=optim.ema_max_decay, schedule=optim.ema_schedule)
        self.streams = RankStreams(loop.seed, self.info.rank, self.device)
        self.step = 0
        self.epoch = 0
        self.batch_in_epoch = 0  # batches of the current epoch already consumed
        self.last_loss = float("nan")
        self.log = LossLog(self.output / "losses.csv", enabled=self.info.is_main)
        self._iterator: Optional[Iterator[TrainingBatch]] = None
        self._started = time.perf_counter()
        if self.info.is_main:
            for folder in (self.output, self.checkpoint_dir):
                for stale in remove_stale_temporaries(folder):
                    LOG.warning("removed %s, left by a killed write", stale)
        if loop.resume:
            self._resume()
        self.log.rewind(self.step)  # rows of a killed run beyond the starting step (all of them at step 0)

    # ----------------------------------------------------------------------------------------------------------------
    def _clusters(self) -> ClusterModel:
        data = self.config.data
        if data.clusters_path:
            return ClusterModel.load(data.clusters_path)
        path = self.output / "clusters.npz"
        if self.info.is_main and not path.is_file():
            descriptors = future_descriptors(self.dataset.futures())
            model = fit_clusters(descriptors, min(data.num_clusters, len(descriptors)), data.cluster_seed)
            model.save(path)
            LOG.info("fitted %d clusters on %d samples -> %s", model.num_clusters, len(descriptors), path)
        barrier(self.info)
        return ClusterModel.load(path)

    def _sample_weights(self) -> Optional[np.ndarray]:
        strategy = self.config.data.balance
        if strategy == "none":
            return None
        if strategy == "scenario":
            return sample_weights("scenario", scenario_types=self.dataset.scenario_types())
        return sample_weights("cluster", future=self.dataset.futures(), clusters=self._clusters())

    def _next_batch(self) -> TrainingBatch:
        while True:
            if self._iterator is None:
                self.sampler.set_epoch(self.epoch)
                self.sampler.set_start(self.batch_in_epoch * self.config.loop.batch_size)
                self._iterator = iter(self.loader)
            try:
                batch = next(self._iterator)
            except StopIteration:
                self._iterator = None
                self.epoch, self.batch_in_epoch = self.epoch + 1, 0
                continue
            except Exception as error:  # a corrupt shard read by a loader worker: its one-line message
                plain = worker_error(error)
                if plain is None:
                    raise
                raise plain from error
            self.batch_in_epoch += 1
            return batch

    def loss(self, batch: TrainingBatch) -> torch.Tensor:
        """The flow-matching loss of one raw batch (augmentation and noise from this rank's generator)."""
        batch = batch.to(self.device)
        augmented = augment(batch.features, batch.future, self.config.augmentation, self.streams.generator)
        x_data = self.net.state_normalizer.normalize(future_to_state(augmented.future))
        model = self.model

        def velocity(x_t: torch.Tensor, t: torch.Tensor, features: Any) -> torch.Tensor:
            return model(features, x_t, t)

        terms = flow_matching_terms(
            velocity,
            augmented.features,
            x_data,
            self.streams.generator,
            self.config.loop.time_sampling,
            self.net.config.time_scale,
        )
        return terms.loss

    def train_step(self) -> Dict[str, float]:
        """One optimizer step; returns its CSV row."""
        loop, optim = self.config.loop, self.config.optim
        self.model.train()
        self.optimizer.zero_grad(set_to_none=True)
        total = torch.zeros((), device=self.device)
        batches: List[TrainingBatch] = []
        local_losses: List[torch.Tensor] = []
        for micro in range(loop.grad_accum_steps):
            batch = self._next_batch()
            last = micro == loop.grad_accum_steps - 1
            sync = self.model.no_sync() if self.info.distributed and not last else nullcontext()  # type: ignore[operator]
            with sync, self.streams.dropout():
                loss = self.loss(batch)
                (loss / loop.grad_accum_steps).backward()
            total += loss.detach()
            batches.append(batch)
            local_losses.append(loss.detach())
        max_norm = optim.grad_clip_norm if optim.grad_clip_norm > 0 else float("inf")
        grad_norm = float(torch.nn.utils.clip_grad_norm_(self.net.parameters(), max_norm))
        mean_loss = float(mean_across_ranks(self.info, total / loop.grad_accum_steps))
        if not (math.isfinite(mean_loss) and math.isfinite(grad_norm)):
            self.optimizer.zero_grad(set_to_none=True)
            raise NonFiniteTrainingError(
                non_finite_message(
                    self.step + 1,
                    mean_loss,
                    grad_norm,
                    batches,
                    [float(value) for value in local_losses],
                    self.dataset.sample_source,
                    self.info.rank,
                )
            )
        lr = self.schedule.get_last_lr()[0]
        self.optimizer.step()
        self.schedule.step()
        self.ema.update(self.net)
        self.step += 1
        self.last_loss = mean_loss
        samples = self.step * loop.grad_accum_steps * loop.batch_size * self.info.world_size
        return {
            "step": self.step,
            "epoch": self.epoch,
            "loss": mean_loss,
            "lr": lr,
            "grad_norm": grad_norm,
            "samples": samples,
            "elapsed_s": time.perf_counter() - self._started,
        }

    def fit(self, until_step: Optional[int] = None) -> TrainResult:
        """Train up to ``min(until_step, max_steps)`` optimizer steps (checkpointing on the way)."""
        loop = self.config.loop
        end = loop.max_steps if until_step is None else min(int(until_step), loop.max_steps)
        self._started = time.perf_counter()
        bar = tqdm(
            total=loop.max_steps,
            initial=self.step,
            unit="step",
            dynamic_ncols=True,
            disable=not (self.info.is_main and loop.progress),
        )
        newest: Optional[Path] = latest_checkpoint(self.checkpoint_dir)
        model_path: Optional[Path] = None
        try:
            while self.step < end:
                row = self.train_step()
                self.log.append(row)
                bar.update(1)
                bar.set_postfix(loss=f"{row['loss']:.4f}", lr=f"{row['lr']:.2e}")
                if self.step % loop.log_every == 0:
                    LOG.info(
                        "step %d epoch %d loss %.5f lr %.3e grad_norm %.3f",
                        self.step,
                        self.epoch,
                        row["loss"],
                        row["lr"],
                        row["grad_norm"],
                    )
                if self.step % loop.checkpoint_every == 0 or self.step == loop.max_steps:
                    newest = self.save_checkpoint()
            if self.step >= loop.max_steps:
                model_path = self.save_model()
        finally:
            bar.close()
        return TrainResult(self.step, self.last_loss, newest, model_path)

    # ----------------------------------------------------------------------------------------------------------------
    def save_checkpoint(self) -> Optional[Path]:
        """Write the full training state (collective: every rank must call it); returns the path on rank 0."""
        states = all_gather_objects(self.info, self.streams.state())
        if not self.info.is_main:
            return None
        training = {
            "step": self.step,
            "epoch": self.epoch,
            "batch_in_epoch": self.batch_in_epoch,
            "world_size": self.info.world_size,
            "optimizer": self.optimizer.state_dict(),
            "schedule": self.schedule.state_dict(),
            "rng": [{k: (v.cpu() if isinstance(v, torch.Tensor) else v) for k, v in s.items()} for s in states],
            "config": self.config.to_dict(),
        }
        path = save_checkpoint(
            checkpoint_path(self.checkpoint_dir, self.step), self.net, self.ema.state_dict(), {"training": training}
        )
        prune_checkpoints(self.checkpoint_dir, self.config.loop.keep_last)
        return path

    def save_model(self) -> Optional[Path]:
        """Rank 0 writes ``model.pt``: the network with the EMA weights (for planning)."""
        if not self.info.is_main:
            return None
        with self.ema.averaged(self.net):
            return save_checkpoint(
                self.output / "model.pt", self.net, extra={"step": self.step, "training_config": self.config.to_dict()}
            )

    def _resume(self) -> None:
        path = latest_checkpoint(self.checkpoint_dir)
        if path is None:
            return
        contents = read_checkpoint(path, map_location="cpu")
        if contents.net.config != self.net.config:
            raise ValueError(
                f"resume: checkpoint {path} has model config {contents.net.config.to_dict()}, the run "
                f"has {self.net.config.to_dict()}"
            )
        training = contents.extra.get("training")
        if not isinstance(training, dict) or contents.ema_state is None:
            raise ValueError(f"resume: {path} is not a training checkpoint (no training state or EMA)")
        self.net.load_state_dict(contents.net.state_dict())
        self.ema.load_state_dict(contents.ema_state)
        self.ema.to(self.device)
        self.optimizer.load_state_dict(training["optimizer"])
        optim = self.config.optim
        for group in self.optimizer.param_groups:  # hyper-parameters come from the config, not the file
            group.update(betas=tuple(optim.betas), eps=optim.eps, weight_decay=optim.weight_decay)
        schedule = self.schedule.state_dict()
        schedule["last_step"] = int(training["schedule"]["last_step"])
        self.schedule.load_state_dict(schedule)
        self.step, self.epoch = int(training["step"]), int(training["epoch"])
        self.batch_in_epoch = int(training["batch_in_epoch"])
        states: List[Dict[str, Any]] = training["rng"]
        if int(training["world_size"]) == self.info.world_size and len(states) == self.info.world_size:
            self.streams.load(states[self.info.rank])
        else:
            LOG.warning(
                "resume: %s was written by %s ranks, this run has %d: fresh random streams, next epoch",
                training["world_size"],
                len(states),
                self.info.world_size,
            )
            self.streams = RankStreams(self.config.loop.seed + self.step, self.info.rank, self.device)
            self.epoch, self.batch_in_epoch = self.epoch + 1, 0
        if self.batch_in_epoch >= self.batches_per_epoch:
            self.epoch, self.batch_in_epoch = self.epoch + 1, 0
        LOG.info("resumed from %s (step %d, epoch %d, batch %d)", path, self.step, self.epoch, self.batch_in_epoch)
