"""Lightning checkpoints of the devkit model wrapper (``run_training model=flow_drive_model``) for the planner.

The devkit's ``run_training`` saves ``LightningModuleWrapper`` checkpoints: a ``torch.save`` dict whose
``state_dict`` holds the wrapper's module under the prefix ``model.``. :class:`FlowDriveModel` keeps its network
under ``net.`` and describes itself in its module *extra state* (``model._extra_state``, written by
:func:`model_extra_state`)::

    {"format": "flowdrive-lightning-model", "format_version": 1, "config": ModelConfig.to_dict(),
     "normalization": NormalizationStats.to_dict(), "ema": EMA.state_dict() or None}

so the checkpoint alone rebuilds the network with the right :class:`ModelConfig`, with the EMA weights when the
EMA callback ran (:func:`read_lightning_checkpoint`). Nothing here imports the devkit or Lightning.

``torch.load(weights_only=True)`` refuses pickled Python objects. A Lightning 2.x checkpoint holds some in its
``hyper_parameters`` (the devkit's objective and metric instances, OmegaConf nodes);
:func:`sanitize_lightning_checkpoint` (run by ``SafeCheckpointCallback`` when the checkpoint is written) replaces
them with plain values. Lightning 1.x calls callbacks before it adds the hyper-parameters and keys callback states by
class, so its checkpoints stay unsafe; :func:`convert_lightning_checkpoint` turns one into a plain FlowDrive
checkpoint when the file is trusted. Such a file may name our classes at the modules they had before the adapters
were split by concern (``flowdrive_planner.nuplan.flow_objective``, ...); the trusted load finds them where they are
now.
"""

from __future__ import annotations

import logging
import os
import pickle
from pathlib import Path
from typing import Any, Dict, List, Mapping, MutableMapping, Optional, Tuple, Union

import torch
from omegaconf import Container, OmegaConf

from flowdrive_planner.features.normalize import NormalizationStats
from flowdrive_planner.model.checkpoint import CheckpointError, check_finite_weights, check_state_dict, save_checkpoint
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.ema import EMA
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.model.shapes import shape_only_network

__all__ = [
    "EXTRA_STATE_FORMAT",
    "EXTRA_STATE_VERSION",
    "NET_PREFIX",
    "convert_lightning_checkpoint",
    "model_extra_state",
    "network_from_lightning_state",
    "parse_model_extra_state",
    "read_lightning_checkpoint",
    "sanitize_lightning_checkpoint",
]

LOG = logging.getLogger(__name__)
PathLike = Union[str, "os.PathLike[str]"]
EXTRA_STATE_FORMAT = "flowdrive-lightning-model"
EXTRA_STATE_VERSION = 1
NET_PREFIX = "net."  # FlowDriveModel.net
_EXTRA_STATE_SUFFIX = "_extra_state"  # torch's state_dict key of a module's get_extra_state()
_PLAIN = (str, int, float, bool, type(None), torch.Tensor, torch.Size, torch.dtype, torch.device)
_DROPPED = object()
# Modules of the classes a run_training checkpoint may pickle, before the adapters were split by concern -> now.
_MOVED_MODULES = {
    f"flowdrive_planner.nuplan.{name}": f"flowdrive_planner.nuplan.{package}.{name}"
    for package, names in (
        ("training", ("model_wrapper", "flow_objective", "ema_callback", "safe_checkpoint_callback", "splitter")),
        ("simulation", ("lightning_checkpoint",)),
    )
    for name in names
}


class _MovedModulesUnpickler(pickle.Unpickler):
    """A full unpickler that finds classes pickled under :data:`_MOVED_MODULES` at their current module."""

    def find_class(self, module_name: str, name: str) -> Any:
        return super().find_class(_MOVED_MODULES.get(module_name, module_name), name)


class _MovedModulesPickle:
    """The ``pickle_module`` of a trusted ``torch.load``: :mod:`pickle` with :class:`_MovedModulesUnpickler`."""

    Unpickler = _MovedModulesUnpickler
    load = staticmethod(pickle.load)


def model_extra_state(net: FlowDriveNet, ema: Optional[EMA] = None) -> Dict[str, Any]:
    """The extra state :class:`FlowDriveModel` stores: format, network config, normalization and EMA (or None)."""
    return {
        "format": EXTRA_STATE_FORMAT,
        "format_version": EXTRA_STATE_VERSION,
        "config": net.config.to_dict(),
        "normalization": net.stats.to_dict(),
        "ema": None if ema is None else ema.state_dict(),
    }


def parse_model_extra_state(state: Any, where: str) -> Tuple[ModelConfig, NormalizationStats, Optional[Dict[str, Any]]]:
    """``(config, stats, ema_state)`` of an extra state written by :func:`model_extra_state`.

    Raises:
        CheckpointError: not that format, a newer version, or an invalid config / normalization (``where`` names the
            file or module in the message).
    """
    if not isinstance(state, Mapping) or state.get("format") != EXTRA_STATE_FORMAT:
        found = sorted(map(str, state)) if isinstance(state, Mapping) else type(state).__name__
        raise CheckpointError(
            f"{where}: expected the FlowDrive model's extra state (format {EXTRA_STATE_FORMAT!r}), found {found}"
        )
    version = state.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= EXTRA_STATE_VERSION:
        raise CheckpointError(f"{where}: format_version expected 1..{EXTRA_STATE_VERSION}, got {version!r}")
    try:
        config = ModelConfig.from_dict(state["config"])
        stats = NormalizationStats.from_dict(state["normalization"])
    except (TypeError, ValueError, KeyError) as error:
        raise CheckpointError(f"{where}: invalid config or normalization ({error})") from error
    ema = state.get("ema")
    if ema is not None and not isinstance(ema, Mapping):
        raise CheckpointError(f"{where}: 'ema' expected an EMA state dict or None, got {type(ema).__name__}")
    return config, stats, None if ema is None else dict(ema)


def _load(path: Path, map_location: Any, trusted: bool) -> Any:
    if not path.is_file():
        raise FileNotFoundError(f"Lightning checkpoint {str(path)!r}: no such file")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises UnpicklingError / RuntimeError for unsafe or foreign files
        lines = [line.strip() for line in str(error).splitlines() if line.strip()]
        named = [line for line in lines if "Unsupported global" in line]  # torch names the first refused class
        detail = (named or lines or [type(error).__name__])[0]
        if trusted:
            LOG.warning("%s: not loadable with weights_only=True (%s); loading it as a trusted pickle", path, detail)
            return torch.load(path, map_location=map_location, weights_only=False, pickle_module=_MovedModulesPickle)
        raise CheckpointError(
            f"Lightning checkpoint {str(path)!r}: torch.load(weights_only=True) refused it ({detail}). Checkpoints "
            "written by Lightning 2.x with the SafeCheckpointCallback (config/training/training_flow_drive_model.yaml) "
            "load safely; for another (e.g. Lightning 1.x) checkpoint you trust, convert it once with "
            "flowdrive_planner.nuplan.simulation.lightning_checkpoint.convert_lightning_checkpoint(path, out, "
            "trusted=True) and load the result with checkpoint_format: flowdrive"
        ) from error


def _extra_state_key(state_dict: Mapping[str, Any], where: str) -> str:
    keys = [
        key
        for key, value in state_dict.items()
        if key.endswith(_EXTRA_STATE_SUFFIX)
        and isinstance(value, Mapping)
        and value.get("format") == EXTRA_STATE_FORMAT
    ]
    if len(keys) != 1:
        problem = "no" if not keys else f"{len(keys)} ({keys})"
        raise CheckpointError(
            f"{where}: expected one FlowDrive model extra state (a '..._extra_state' entry of "
            f"format {EXTRA_STATE_FORMAT!r}, e.g. 'model._extra_state') in the state_dict, found "
            f"{problem}; was it trained with model=flow_drive_model?"
        )
    return keys[0]


def network_from_lightning_state(
    state_dict: Mapping[str, Any], where: str, use_ema: bool = True, allow_non_finite: bool = False
) -> FlowDriveNet:
    """The :class:`FlowDriveNet` of a Lightning ``state_dict`` (eval mode), with the EMA weights when stored and
    ``use_ema``. The stored shapes are checked against the config before the network is built; NaN or inf weights
    are refused unless ``allow_non_finite``.

    Raises:
        CheckpointError: no (or several) FlowDrive extra states, network keys that do not match the stored config
            (missing / unexpected keys and shapes are named), or non-finite weights.
    """
    key = _extra_state_key(state_dict, where)
    config, stats, ema_state = parse_model_extra_state(state_dict[key], f"{where} [{key}]")
    prefix = key[: -len(_EXTRA_STATE_SUFFIX)] + NET_PREFIX
    weights = {name[len(prefix) :]: value for name, value in state_dict.items() if name.startswith(prefix)}
    # shapes first, against a network without memory (a config claiming a huge width must not allocate it)
    check_state_dict(weights, shape_only_network(config, stats), f"{where} (prefix {prefix!r})")
    if not allow_non_finite:
        check_finite_weights(weights, where)
        if use_ema and ema_state is not None:
            check_finite_weights(ema_state, where, "EMA weights")
    net = FlowDriveNet(config, stats)
    net.load_state_dict(weights, strict=True)
    if use_ema and ema_state is not None:
        ema = EMA(net)
        try:
            ema.load_state_dict(ema_state)
        except ValueError as error:
            raise CheckpointError(f"{where}: the stored EMA does not match the network ({error})") from error
        ema.copy_to(net)
    return net.eval()


def read_lightning_checkpoint(path: PathLike, map_location: Any = "cpu", use_ema: bool = True) -> FlowDriveNet:
    """The network of a ``run_training`` checkpoint of ``model=flow_drive_model`` (eval mode).

    Loaded with ``torch.load(weights_only=True)``; the EMA weights are used when the checkpoint has them and
    ``use_ema`` (the EMA callback ran), else the trained weights.

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: not loadable with ``weights_only=True`` (the message says how to convert a trusted file),
            not a Lightning checkpoint, or not one of the FlowDrive model wrapper.
    """
    source = Path(path)
    payload = _load(source, map_location, trusted=False)
    return _network(payload, source, use_ema)


def _network(payload: Any, source: Path, use_ema: bool) -> FlowDriveNet:
    where = f"Lightning checkpoint {str(source)!r}"
    if not isinstance(payload, Mapping) or not isinstance(payload.get("state_dict"), Mapping):
        found = sorted(map(str, payload)) if isinstance(payload, Mapping) else type(payload).__name__
        raise CheckpointError(f"{where}: expected a Lightning checkpoint (a dict with a 'state_dict'), found {found}")
    return network_from_lightning_state(payload["state_dict"], where, use_ema)


def convert_lightning_checkpoint(
    source: PathLike, target: PathLike, use_ema: bool = True, trusted: bool = False
) -> Path:
    """Write the network of a Lightning checkpoint as a plain FlowDrive checkpoint (``checkpoint_format:
    flowdrive``, :func:`~flowdrive_planner.model.checkpoint.save_checkpoint`); returns ``target``.

    ``trusted=True`` falls back to a full unpickling (arbitrary code) when ``weights_only=True`` refuses the file:
    only for files you trust.
    """
    source_path = Path(source)
    net = _network(_load(source_path, "cpu", trusted), source_path, use_ema)
    return save_checkpoint(target, net, extra={"converted_from": str(source_path), "ema": bool(use_ema)})


# --------------------------------------------------------------------------------------------------------------------
def _weights_only_value(value: Any, where: str, dropped: List[str]) -> Any:
    if isinstance(value, _PLAIN):
        return value
    if isinstance(value, Container):
        return _weights_only_value(OmegaConf.to_container(value, resolve=False), where, dropped)
    if isinstance(value, Mapping):
        result: Dict[Any, Any] = {}
        for key, item in value.items():
            name = key if isinstance(key, (str, int)) else getattr(key, "__qualname__", str(key))
            converted = _weights_only_value(item, f"{where}[{name!r}]", dropped)
            if converted is not _DROPPED:
                result[name] = converted
        return result
    if isinstance(value, (list, tuple)):
        items = [_weights_only_value(item, f"{where}[{index}]", dropped) for index, item in enumerate(value)]
        kept = [item for item in items if item is not _DROPPED]
        return kept if isinstance(value, list) else tuple(kept)
    dropped.append(f"{where} ({type(value).__module__}.{type(value).__qualname__})")
    return _DROPPED


def sanitize_lightning_checkpoint(checkpoint: MutableMapping[str, Any]) -> List[str]:
    """Make a checkpoint dict loadable with ``torch.load(weights_only=True)``, in place.

    Every entry except ``state_dict`` is rewritten with plain values only: OmegaConf nodes become containers,
    mapping keys that are classes become their qualified names, and any other object (the devkit's objective and
    metric instances in ``hyper_parameters``) is dropped from its list or mapping. The dropped entries are listed
    under ``flowdrive_sanitized`` and returned. For inference nothing is lost: the devkit's
    ``LightningModuleWrapper.load_from_checkpoint(path, model=...)`` then builds without objectives and metrics.
    """
    dropped: List[str] = []
    for key in list(checkpoint):
        if key == "state_dict":
            continue
        converted = _weights_only_value(checkpoint[key], key, dropped)
        if converted is _DROPPED:
            del checkpoint[key]
        else:
            checkpoint[key] = converted
    checkpoint["flowdrive_sanitized"] = list(dropped)
    return dropped
