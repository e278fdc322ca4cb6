"""Training configuration: typed dataclasses, loaded from YAML (OmegaConf) with ``key=value`` overrides.

``config/training/paper.yaml`` (the published setup) and ``config/training/small_cpu.yaml`` list every field; see
``docs/training.md``. Unknown keys are errors; absent keys take the defaults below.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Type, TypeVar, Union

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.training.augmentation import AugmentationConfig
from flowdrive_planner.training.balancing import BALANCE_STRATEGIES

__all__ = ["DataConfig", "LoopConfig", "OptimConfig", "TrainingConfig", "load_training_config"]

PathLike = Union[str, "os.PathLike[str]"]
T = TypeVar("T")


@dataclass(frozen=True)
class DataConfig:
    """Where the samples come from and how they are balanced."""

    path: str = ""  # export folder / index.json, official .npz folder, or a JSON list of .npz names
    balance: str = "cluster"  # none | scenario | cluster
    clusters_path: Optional[str] = None  # cluster model (.npz/.json); None: fit on the data, saved in the run folder
    num_clusters: int = 20  # K
    cluster_seed: int = 42  # k-means seed
    num_workers: int = 0  # DataLoader worker processes
    max_open_shards: int = 4  # memory-mapped shards kept open per process

    def __post_init__(self) -> None:
        if self.balance not in BALANCE_STRATEGIES:
            raise ValueError(f"DataConfig.balance: expected one of {BALANCE_STRATEGIES}, got {self.balance!r}")
        for name in ("num_clusters", "max_open_shards"):
            if getattr(self, name) < 1:
                raise ValueError(f"DataConfig.{name}: expected >= 1, got {getattr(self, name)}")
        if self.num_workers < 0:
            raise ValueError(f"DataConfig.num_workers: expected >= 0, got {self.num_workers}")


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
    ema_schedule: str = "warmup"  # warmup: min((1 + u) / (10 + u), max) (official) | constant

    def __post_init__(self) -> None:
        if not self.lr > 0 or self.weight_decay < 0 or self.eps <= 0 or self.grad_clip_norm < 0:
            raise ValueError(
                f"OptimConfig: expected lr > 0, weight_decay >= 0, eps > 0, grad_clip_norm >= 0, got "
                f"{self.lr}, {self.weight_decay}, {self.eps}, {self.grad_clip_norm}"
            )
        if len(self.betas) != 2 or not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"OptimConfig.betas: expected two values in [0, 1), got {self.betas}")
        if self.warmup_steps < 0:
            raise ValueError(f"OptimConfig.warmup_steps: expected >= 0, got {self.warmup_steps}")
        if self.ema_schedule not in ("warmup", "constant"):
            raise ValueError(f"OptimConfig.ema_schedule: expected 'warmup' or 'constant', got {self.ema_schedule!r}")


@dataclass(frozen=True)
class LoopConfig:
    """Steps, batches, seeds, checkpoints and logging."""

    output_dir: str = "runs/train"  # checkpoints/, losses.csv, clusters.npz, model.pt
    max_steps: int = 1000  # optimizer steps of the whole run (the schedule's length)
    batch_size: int = 350  # samples per process and micro-batch
    grad_accum_steps: int = 1  # micro-batches per optimizer step
    seed: int = 33  # model init and sampler (shared); noise, augmentation and dropout streams add the rank
    time_sampling: str = "grid"  # grid (official, t = k / 2000) | uniform
    checkpoint_every: int = 1000  # [optimizer steps]
    keep_last: int = 3  # checkpoints kept
    log_every: int = 50  # [optimizer steps] between log lines (the CSV gets every step)
    resume: bool = True  # continue from the newest checkpoint in output_dir/checkpoints
    progress: bool = True  # tqdm bar on rank 0
    num_threads: Optional[int] = None  # torch intra-op threads per process (None: torch's default)
    device: str = "auto"  # auto (cuda:LOCAL_RANK if available, else cpu) | cpu | cuda

    def __post_init__(self) -> None:
        for name in ("max_steps", "batch_size", "grad_accum_steps", "checkpoint_every", "keep_last", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"LoopConfig.{name}: expected >= 1, got {getattr(self, name)}")
        if self.time_sampling not in ("grid", "uniform"):
            raise ValueError(f"LoopConfig.time_sampling: expected 'grid' or 'uniform', got {self.time_sampling!r}")
        if self.num_threads is not None and self.num_threads < 1:
            raise ValueError(f"LoopConfig.num_threads: expected >= 1 or null, got {self.num_threads}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"LoopConfig.device: expected auto, cpu or cuda, got {self.device!r}")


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
        return _plain(asdict(self))

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> TrainingConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` naming them."""
        return _build(cls, mapping, "TrainingConfig")


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _build(cls: Type[T], mapping: Mapping[str, Any], where: str) -> T:
    if not isinstance(mapping, Mapping):
        raise ValueError(f"{where}: expected a mapping, got {type(mapping).__name__}")
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(mapping) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; expected a subset of {sorted(known)}")
    values: Dict[str, Any] = {}
    defaults = cls()
    for name, value in mapping.items():
        default = getattr(defaults, name)
        if is_dataclass(default):
            values[name] = _build(type(default), value or {}, f"{where}.{name}")
        elif isinstance(default, tuple) and isinstance(value, (list, tuple)):
            values[name] = tuple(value)
        else:
            values[name] = value
    return cls(**values)


def load_training_config(path: Optional[PathLike] = None, overrides: Sequence[str] = ()) -> TrainingConfig:
    """Read a YAML file (or the defaults when ``path`` is None) and apply ``key.sub=value`` overrides."""
    from omegaconf import OmegaConf

    base: Any = OmegaConf.create(TrainingConfig().to_dict())
    if path is not None:
        source = Path(path)
        if not source.is_file():
            raise FileNotFoundError(f"training config {source}: no such file")
        base = OmegaConf.merge(base, OmegaConf.load(source))
    bad = [item for item in overrides if "=" not in item]
    if bad:
        raise ValueError(f"training config overrides: expected key=value, got {bad}")
    if overrides:
        base = OmegaConf.merge(base, OmegaConf.from_dotlist(list(overrides)))
    return TrainingConfig.from_dict(OmegaConf.to_container(base, resolve=True))  # type: ignore[arg-type]
