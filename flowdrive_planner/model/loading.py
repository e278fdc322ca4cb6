"""The one way every planner gets its network: :func:`load_network` resolves the source (a checkpoint path, the
network shipped in the package, or random weights for smoke tests), reads it in the requested format and keeps one
eval-mode copy per process.

Formats: ``flowdrive`` (:func:`~flowdrive_planner.model.checkpoint.load_checkpoint`) and ``official`` (the released
``.pth``, :func:`~flowdrive_planner.model.checkpoint.import_official_checkpoint`); an adapter adds its own with
``readers`` (the devkit planner adds ``lightning``), so this layer never imports the adapters.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Callable, Dict, Mapping, Optional, Tuple, Union

import torch

from flowdrive_planner.model.checkpoint import import_official_checkpoint, load_checkpoint
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.weights import embedded_checkpoint

__all__ = ["BUILT_IN_READERS", "NetworkReader", "clear_network_cache", "load_network", "resolve_checkpoint_path"]

LOG = logging.getLogger(__name__)

NetworkReader = Callable[[Path, torch.device], FlowDriveNet]
"""Reads the network of a checkpoint file onto a device."""

BUILT_IN_READERS: Mapping[str, NetworkReader] = {
    "flowdrive": lambda path, device: load_checkpoint(path, map_location=device),
    "official": lambda path, device: import_official_checkpoint(path),
}

# Networks loaded in this process, keyed by (source, format, device, file modification time); read-only use.
_NETWORKS: Dict[Tuple[str, str, str, float], FlowDriveNet] = {}


def clear_network_cache() -> None:
    """Forget the networks loaded in this process."""
    _NETWORKS.clear()


def resolve_checkpoint_path(checkpoint: Optional[Union[str, os.PathLike[str]]], checkpoint_format: str) -> Path:
    """The checkpoint file to read: ``checkpoint`` (``~`` and environment variables expanded), or the network
    shipped in the package when it is None.

    Raises:
        ValueError: ``checkpoint`` is None with a format other than ``flowdrive`` (the shipped file is ours).
        FileNotFoundError: the path does not name a file, or the shipped file is missing (the message names it).
    """
    if checkpoint is None:
        if checkpoint_format != "flowdrive":
            raise ValueError(f"no checkpoint path given for checkpoint_format {checkpoint_format!r}; give its path")
        path = embedded_checkpoint()
        LOG.info("no checkpoint given; using the embedded model %s", path)
        return path
    path = Path(os.path.expandvars(os.path.expanduser(str(checkpoint))))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist or is not a file")
    return path


def load_network(
    checkpoint: Optional[Union[str, os.PathLike[str]]],
    checkpoint_format: str = "flowdrive",
    device: Union[str, torch.device] = "cpu",
    readers: Optional[Mapping[str, NetworkReader]] = None,
    random_weights_seed: Optional[int] = None,
) -> FlowDriveNet:
    """The eval-mode network of ``checkpoint`` on ``device``, loaded once per process (read-only use: callers must
    not train or modify it).

    Args:
        checkpoint: a checkpoint path, or None for the network shipped in the package
            (:mod:`flowdrive_planner.weights`) or, with ``random_weights_seed``, random weights.
        checkpoint_format: a key of :data:`BUILT_IN_READERS` or of ``readers``.
        device: where the network lives.
        readers: extra formats (an adapter's own checkpoint formats).
        random_weights_seed: with ``checkpoint`` None, a default-size network with random weights drawn from this
            seed (smoke tests; the global RNG is left untouched).

    Raises:
        ValueError: an unknown format, or no checkpoint for a format other than ``flowdrive``.
        FileNotFoundError: the path does not name a file.
        CheckpointError: the file is not a checkpoint of ``checkpoint_format``.
    """
    device = torch.device(device)
    formats = {**BUILT_IN_READERS, **(readers or {})}
    if checkpoint_format not in formats:
        raise ValueError(f"checkpoint_format: expected one of {sorted(formats)}, got {checkpoint_format!r}")
    if checkpoint is None and random_weights_seed is not None:
        key = (f"<random:{random_weights_seed}>", "random", str(device), 0.0)
        if key not in _NETWORKS:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int(random_weights_seed))
                net = FlowDriveNet(ModelConfig())
            _NETWORKS[key] = net.to(device).eval()
        return _NETWORKS[key]
    path = resolve_checkpoint_path(checkpoint, checkpoint_format)
    key = (str(path.resolve()), checkpoint_format, str(device), path.stat().st_mtime)
    if key not in _NETWORKS:
        _NETWORKS[key] = formats[checkpoint_format](path, device).to(device).eval()
        LOG.info("loaded %s (%s) on %s", path, checkpoint_format, device)
    return _NETWORKS[key]
