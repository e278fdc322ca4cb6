"""Training configuration: typed dataclasses, loaded from YAML (OmegaConf) with ``key=value`` overrides.

``config/training/paper.yaml`` (the published setup) and ``config/training/small_cpu.yaml`` list every field; see
``docs/training.md``. Unknown keys are errors; absent keys take the defaults below.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Literal, Mapping, Optional, Sequence, Tuple, Union

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.flow.path import TimeSampling
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.ema import EMASchedule
from flowdrive_planner.training.augmentation import AugmentationConfig
from flowdrive_planner.training.balancing import BalanceStrategy
from flowdrive_planner.validation import check_fields, check_int, check_non_negative, check_numbers, check_positive

__all__ = ["DataConfig", "LoopConfig", "OptimConfig", "TrainingConfig", "load_training_config"]

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class DataConfig:
    """Where the samples come from and how they are balanced."""

    # export folder / index.json, official .npz folder, or a JSON list of .npz names; "" or null (`data.path=`): none
    path: Optional[str] = ""
    balance: BalanceStrategy = "cluster"  # none | scenario | cluster
    clusters_path: Optional[str] = None  # cluster model (.npz/.json); None: fit on the data, saved in the run folder
    num_clusters: int = 20  # K
    cluster_seed: int = 42  # k-means seed
    num_workers: int = 0  # DataLoader worker processes
    max_open_shards: int = 4  # memory-mapped shards kept open per process

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_int, ("num_clusters", "max_open_shards"), minimum=1)
        check_int("DataConfig.num_workers", self.num_workers, minimum=0)


@dataclass(frozen=True)
class OptimConfig:
    """AdamW, the warm-up + cosine schedule, clipping and EMA."""

    lr: float = 5e-4  # peak learning rate
    weight_decay: float = 1e-5
    betas: Tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    warmup_steps: int = 1500  # [optimizer steps], independent of accumulation
    min_lr_ratio: float = 0.0  # final lr / peak lr
    grad_clip_norm: float = 5.0  # global L2 norm; 0 disables clipping
    ema_max_decay: float = 0.9999
    ema_schedule: EMASchedule = "warmup"  # warmup: min((1 + u) / (10 + u), max) (official) | constant

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_positive, ("lr", "eps"))
        check_fields(self, check_non_negative, ("weight_decay", "grad_clip_norm"))
        check_numbers("OptimConfig.betas", self.betas, at_least=0.0, below=1.0)
        check_int("OptimConfig.warmup_steps", self.warmup_steps, minimum=0)


@dataclass(frozen=True)
class LoopConfig:
    """Steps, batches, seeds, checkpoints and logging."""

    output_dir: str = "runs/train"  # checkpoints/, losses.csv, clusters.npz, model.pt
    max_steps: int = 1000  # optimizer steps of the whole run (the schedule's length)
    batch_size: int = 350  # samples per process and micro-batch
    grad_accum_steps: int = 1  # micro-batches per optimizer step
    seed: int = 33  # model init and sampler (shared); noise, augmentation and dropout streams add the rank
    time_sampling: TimeSampling = "grid"  # grid (official, t = k / 2000) | uniform
    checkpoint_every: int = 1000  # [optimizer steps]
    keep_last: int = 3  # checkpoints kept
    log_every: int = 50  # [optimizer steps] between log lines (the CSV gets every step)
    resume: bool = True  # continue from the newest checkpoint in output_dir/checkpoints
    # a model file (save_checkpoint, e.g. a model.pt) whose weights start the run (fine-tuning); the model section
    # must describe its network. None: fresh initialisation. A checkpoint to resume from takes precedence.
    init_checkpoint: Optional[str] = None
    progress: bool = True  # tqdm bar on rank 0
    num_threads: Optional[int] = None  # torch intra-op threads per process (None: torch's default)
    device: Literal["auto", "cpu", "cuda"] = "auto"  # auto (cuda:LOCAL_RANK if available, else cpu) | cpu | cuda

    def __post_init__(self) -> None:
        check_types(self)
        counts = ("max_steps", "batch_size", "grad_accum_steps", "checkpoint_every", "keep_last", "log_every")
        check_fields(self, check_int, counts, minimum=1)
        if self.num_threads is not None:
            check_int("LoopConfig.num_threads", self.num_threads, minimum=1)


@dataclass(frozen=True)
class TrainingConfig:
    """Everything a training run needs (``model`` is the network's :class:`ModelConfig`)."""

    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    augmentation: AugmentationConfig = field(default_factory=AugmentationConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)

    def to_dict(self) -> Dict[str, Any]:
        """Plain nested mapping (tuples as lists; for YAML and checkpoints)."""
        return to_mapping(self)

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> TrainingConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` naming them."""
        return from_mapping(cls, mapping)


def _config_error(what: str, error: Exception) -> ValueError:
    """A YAML / OmegaConf error as one line (their messages continue with the full key and object type)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return ValueError(f"{what}: {lines[0] if lines else type(error).__name__} ({type(error).__name__})")


def load_training_config(path: Optional[PathLike] = None, overrides: Sequence[str] = ()) -> TrainingConfig:
    """Read a YAML file (or the defaults when ``path`` is None) and apply ``key.sub=value`` overrides.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: a file or override that does not parse or merge (YAML syntax, an interpolation, a list where
            a section belongs: one line naming it), an unknown key or a value of the wrong type.
    """
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    problems = (OmegaConfBaseException, yaml.YAMLError)
    base: Any = OmegaConf.create(TrainingConfig().to_dict())
    if path is not None:
        source = Path(path)
        if not source.is_file():
            raise FileNotFoundError(f"training config {source}: no such file")
        try:
            base = OmegaConf.merge(base, OmegaConf.load(source))
        except problems as error:
            raise _config_error(f"training config {source}", error) from error
    bad = [item for item in overrides if "=" not in item]
    if bad:
        raise ValueError(f"training config overrides: expected key=value, got {bad}")
    for item in overrides:  # one at a time, so that the message names the override at fault
        try:
            base = OmegaConf.merge(base, OmegaConf.from_dotlist([item]))
        except problems as error:
            raise _config_error(f"training config override {item!r}", error) from error
    try:
        mapping = OmegaConf.to_container(base, resolve=True)
    except problems as error:
        raise _config_error("training config (file and overrides)", error) from error
    return TrainingConfig.from_dict(mapping)  # type: ignore[arg-type]
