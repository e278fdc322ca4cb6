"""Checkpoints: our format (save/load) and the official FlowDrive format (import/export).

Our format is one ``torch.save`` dict loadable with ``weights_only=True``::

    {"format": "flowdrive-checkpoint", "format_version": 1, "config": ModelConfig.to_dict(),
     "normalization": NormalizationStats.to_dict(), "state_dict": net.state_dict(),
     "ema_state": dict or None, "extra": dict}

The official format (``flow_drive_model.pth``) holds two diffusers ``EMAModel`` state dicts whose
``shadow_params`` are *positional* lists in ``module.parameters()`` order: ``ema_encoder_state_dict`` (152 tensors)
and ``ema_decoder_state_dict`` (99; older files call it ``ema_state_dict``). The official decoder predicts
noise - data; ours predicts data - noise, so import and export negate the final output Linear.

Loading checks before it builds anything: the stored tensors against the shapes the stored config implies (on
``meta`` tensors, :mod:`flowdrive_planner.model.shapes`, so a config claiming huge sizes costs no memory), and every
weight for NaN / inf (refused unless ``allow_non_finite=True``). Writes are atomic and leave no temporary file on
an error; a full disk is an ``OSError`` naming the file.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import torch
from torch import nn

from flowdrive_planner.atomic_files import atomic_write
from flowdrive_planner.features.normalize import NormalizationStats
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.decoder import TrajectoryDecoder
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.model.shapes import shape_only_network

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "CheckpointContents",
    "CheckpointError",
    "check_finite_weights",
    "check_state_dict",
    "export_official_checkpoint",
    "import_official_checkpoint",
    "load_checkpoint",
    "read_checkpoint",
    "save_checkpoint",
]

LOG = logging.getLogger(__name__)
PathLike = Union[str, "os.PathLike[str]"]
FORMAT_NAME = "flowdrive-checkpoint"
FORMAT_VERSION = 1
OFFICIAL_ENCODER_KEY = "ema_encoder_state_dict"
OFFICIAL_DECODER_KEYS = ("ema_decoder_state_dict", "ema_state_dict")  # the second is the legacy name
_PLAIN = (str, int, float, bool, type(None), torch.Tensor)


class CheckpointError(ValueError):
    """A file is not a (matching) checkpoint; the message says what was expected and what was found."""


@dataclass(frozen=True, eq=False)
class CheckpointContents:
    """Everything :func:`read_checkpoint` returns: the network (eval mode) plus the stored extras."""

    net: FlowDriveNet
    ema_state: Optional[Dict[str, Any]] = None
    extra: Dict[str, Any] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION


def _check_plain(value: Any, where: str) -> None:
    """``value`` must survive ``torch.load(weights_only=True)``: tensors, numbers, strings, lists, dicts."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, (str, int)):
                raise CheckpointError(f"{where}: expected str/int keys, got {type(key).__name__}")
            _check_plain(item, f"{where}[{key!r}]")
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            _check_plain(item, f"{where}[{index}]")
    elif not isinstance(value, _PLAIN):
        raise CheckpointError(
            f"{where}: expected tensors, numbers, strings, lists or dicts (weights_only loading), "
            f"got {type(value).__name__}"
        )


def _atomic_save(payload: Dict[str, Any], path: PathLike) -> Path:
    """``torch.save`` through :func:`~flowdrive_planner.atomic_files.atomic_write` (fsynced; a full disk is an
    ``OSError`` naming ``path`` and leaves no temporary file)."""

    def write(stream: BinaryIO) -> None:
        torch.save(payload, stream)

    return atomic_write(path, write, fsync=True)


def _non_finite(value: Any, where: str, found: List[str]) -> List[str]:
    """Append to ``found`` the places under ``value`` (nested dicts / lists) holding a non-finite float tensor."""
    if isinstance(value, torch.Tensor):
        if (value.is_floating_point() or value.is_complex()) and not value.is_meta and not bool(value.isfinite().all()):
            found.append(where)
    elif isinstance(value, Mapping):
        for key, item in value.items():
            _non_finite(item, f"{where}[{key!r}]", found)
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            _non_finite(item, f"{where}[{index}]", found)
    return found


def check_finite_weights(value: Any, where: str, name: str = "weights") -> None:
    """Raise :class:`CheckpointError` naming every tensor under ``value`` (a state dict, an EMA state, a list of
    tensors) that holds NaN or inf; ``name`` says what ``value`` is in the message."""
    found = _non_finite(value, name, [])
    if found:
        raise CheckpointError(
            f"{where}: non-finite values (NaN or inf) in {_names(found)}; refusing to load them "
            "(allow_non_finite=True loads them anyway)"
        )


def save_checkpoint(
    path: PathLike,
    net: FlowDriveNet,
    ema_state: Optional[Dict[str, Any]] = None,
    extra: Optional[Dict[str, Any]] = None,
) -> Path:
    """Write ``net`` (config, normalization stats, state dict) plus optional EMA state and extras to ``path``
    atomically (temporary file in the same folder, then ``os.replace``). Returns the path."""
    payload: Dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "config": net.config.to_dict(),
        "normalization": net.stats.to_dict(),
        "state_dict": net.state_dict(),
        "ema_state": ema_state,
        "extra": dict(extra or {}),
    }
    _check_plain(payload["ema_state"], "save_checkpoint: ema_state")
    _check_plain(payload["extra"], "save_checkpoint: extra")
    return _atomic_save(payload, path)


def _torch_load(path: PathLike, map_location: Any) -> Any:
    if not Path(path).is_file():
        raise FileNotFoundError(f"checkpoint {path}: no such file")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises several types for foreign or unsafe files
        raise CheckpointError(
            f"checkpoint {path}: not a torch weights file loadable with weights_only=True "
            f"({type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''})"
        ) from error


def _names(names: Sequence[str], limit: int = 10) -> str:
    shown = ", ".join(names[:limit])
    return f"[{shown}{f', ... and {len(names) - limit} more' if len(names) > limit else ''}]"


def check_state_dict(state: Mapping[str, Any], net: nn.Module, where: str) -> None:
    expected = net.state_dict()
    missing = [name for name in expected if name not in state]
    unexpected = [name for name in state if name not in expected]
    shapes = [
        f"{name}: expected {tuple(expected[name].shape)}, got {tuple(state[name].shape)}"
        for name in expected
        if name in state and isinstance(state[name], torch.Tensor) and state[name].shape != expected[name].shape
    ]
    not_tensors = [name for name in expected if name in state and not isinstance(state[name], torch.Tensor)]
    problems = []
    if missing:
        problems.append(f"missing keys {_names(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {_names(unexpected)}")
    if shapes:
        problems.append(f"shape mismatches {_names(shapes)}")
    if not_tensors:
        problems.append(f"non-tensor values {_names(not_tensors)}")
    if problems:
        raise CheckpointError(
            f"{where}: state_dict does not match the network built from its config: " + "; ".join(problems)
        )


def read_checkpoint(path: PathLike, map_location: Any = "cpu", allow_non_finite: bool = False) -> CheckpointContents:
    """Load a checkpoint written by :func:`save_checkpoint`: the network (eval mode), EMA state and extras.

    The stored tensors are compared with the shapes the stored config implies (:func:`shape_only_network`: no
    memory) before the network is built, so a config that does not match its tensors costs nothing whatever
    sizes it claims. Weights or EMA values with NaN or inf are refused unless ``allow_non_finite``.

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: not a torch file, an official checkpoint (use ``flowdrive import-official``), another
            format, a newer format version, a state dict that does not match its config (missing/unexpected
            keys or shapes are named), or non-finite weights (named).
    """
    payload = _torch_load(path, map_location)
    if isinstance(payload, Mapping) and (
        OFFICIAL_ENCODER_KEY in payload or any(k in payload for k in OFFICIAL_DECODER_KEYS)
    ):
        raise CheckpointError(
            f"checkpoint {path}: this is an official FlowDrive checkpoint (EMA shadow lists); "
            f"convert it with `flowdrive import-official {path} OUT.pt` or "
            f"flowdrive_planner.model.import_official_checkpoint()"
        )
    if not isinstance(payload, Mapping) or payload.get("format") != FORMAT_NAME:
        found = sorted(map(str, payload)) if isinstance(payload, Mapping) else type(payload).__name__
        raise CheckpointError(
            f"checkpoint {path}: not a flowdrive checkpoint (expected a dict with "
            f"format={FORMAT_NAME!r}), found {found}"
        )
    version = payload.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path}: format_version expected 1..{FORMAT_VERSION}, got {version!r}")
    for key in ("config", "normalization", "state_dict"):
        if not isinstance(payload.get(key), Mapping):
            raise CheckpointError(
                f"checkpoint {path}: expected a dict under {key!r}, got {type(payload.get(key)).__name__}"
            )
    try:
        config = ModelConfig.from_dict(payload["config"])
        stats = NormalizationStats.from_dict(payload["normalization"])
    except (TypeError, ValueError, KeyError) as error:
        raise CheckpointError(f"checkpoint {path}: invalid config or normalization ({error})") from error
    check_state_dict(payload["state_dict"], shape_only_network(config, stats), f"checkpoint {path}")
    if not allow_non_finite:
        check_finite_weights(payload["state_dict"], f"checkpoint {path}", "state_dict")
        check_finite_weights(payload.get("ema_state"), f"checkpoint {path}", "ema_state")
    net = FlowDriveNet(config, stats)
    net.load_state_dict(payload["state_dict"], strict=True)
    net.eval()
    return CheckpointContents(net, payload.get("ema_state"), dict(payload.get("extra") or {}), version)


def load_checkpoint(path: PathLike, map_location: Any = "cpu", allow_non_finite: bool = False) -> FlowDriveNet:
    """The network stored by :func:`save_checkpoint` (eval mode); see :func:`read_checkpoint` for the checks."""
    return read_checkpoint(path, map_location, allow_non_finite).net


# --------------------------------------------------------------------------------------------------------------------
def _official_parameters(module: nn.Module, extra_prefixes: Sequence[str] = ()) -> List[Tuple[str, nn.Parameter]]:
    """Named parameters in registration order, without those the official network lacks."""
    return [(n, p) for n, p in module.named_parameters() if not any(n.startswith(x) for x in extra_prefixes)]


def _shadow_list(payload: Mapping[str, Any], keys: Sequence[str], path: PathLike) -> Tuple[str, List[Any]]:
    for key in keys:
        if key in payload:
            entry = payload[key]
            shadow = entry.get("shadow_params") if isinstance(entry, Mapping) else None
            if not isinstance(shadow, (list, tuple)):
                raise CheckpointError(
                    f"official checkpoint {path}: {key} expected an EMA state dict with a "
                    f"'shadow_params' list, got {type(entry).__name__}"
                )
            return key, list(shadow)
    raise CheckpointError(
        f"official checkpoint {path}: expected key {' or '.join(map(repr, keys))}, found {sorted(map(str, payload))}"
    )


def _copy_shadow(target: List[Tuple[str, nn.Parameter]], shadow: List[Any], where: str) -> None:
    if len(shadow) != len(target):
        raise CheckpointError(
            f"{where}: expected {len(target)} tensors in the official parameter order, got "
            f"{len(shadow)} (truncated or from a different architecture)"
        )
    for index, ((name, parameter), value) in enumerate(zip(target, shadow)):
        if not isinstance(value, torch.Tensor) or value.shape != parameter.shape:
            got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
            raise CheckpointError(f"{where}[{index}] ({name}): expected shape {tuple(parameter.shape)}, got {got}")
    with torch.no_grad():
        for (_, parameter), value in zip(target, shadow):
            parameter.copy_(value.to(parameter.dtype))


def import_official_checkpoint(
    path: PathLike,
    config: Optional[ModelConfig] = None,
    stats: Optional[NormalizationStats] = None,
    allow_non_finite: bool = False,
) -> FlowDriveNet:
    """Build a :class:`FlowDriveNet` from an official ``.pth`` (EMA weights), in eval mode.

    The positional shadow lists are checked (count and every shape against our registration order), copied, and
    the final output Linear is negated (official velocity = noise - data, ours = data - noise). ``config`` may
    set flags (e.g. ``first_token_always_valid=True`` for the official behaviour in scenes without a first
    neighbour); parameters the official network lacks keep their initial values. Shadow tensors with NaN or inf
    are refused unless ``allow_non_finite``.
    """
    payload = _torch_load(path, "cpu")
    if not isinstance(payload, Mapping):
        raise CheckpointError(f"official checkpoint {path}: expected a dict, got {type(payload).__name__}")
    if payload.get("format") == FORMAT_NAME:
        raise CheckpointError(
            f"official checkpoint {path}: this is already a flowdrive checkpoint; use load_checkpoint"
        )
    net = FlowDriveNet(config, stats)
    encoder_key, encoder_shadow = _shadow_list(payload, (OFFICIAL_ENCODER_KEY,), path)
    decoder_key, decoder_shadow = _shadow_list(payload, OFFICIAL_DECODER_KEYS, path)
    if not allow_non_finite:
        check_finite_weights(encoder_shadow, f"official checkpoint {path}", f"{encoder_key}.shadow_params")
        check_finite_weights(decoder_shadow, f"official checkpoint {path}", f"{decoder_key}.shadow_params")
    _copy_shadow(_official_parameters(net.encoder), encoder_shadow, f"{path}: {encoder_key}.shadow_params")
    decoder_target = _official_parameters(net.decoder, TrajectoryDecoder.EXTRA_PREFIXES)
    _copy_shadow(decoder_target, decoder_shadow, f"{path}: {decoder_key}.shadow_params")
    output = net.decoder.final_layer.output_linear
    with torch.no_grad():
        output.weight.neg_()
        output.bias.neg_()
    step = payload[decoder_key].get("optimization_step")
    LOG.info("imported official checkpoint %s (EMA optimization_step=%s)", path, step)
    return net.eval()


def export_official_checkpoint(path: PathLike, net: FlowDriveNet) -> Path:
    """Write ``net`` in the official format (inverse of :func:`import_official_checkpoint`, output sign
    restored); parameters the official network lacks are not written. Written atomically."""
    output = net.decoder.final_layer.output_linear

    def shadow(pairs: List[Tuple[str, nn.Parameter]]) -> List[torch.Tensor]:
        values = []
        for _, parameter in pairs:
            value = parameter.detach().clone().cpu()
            if parameter is output.weight or parameter is output.bias:
                value = -value
            values.append(value)
        return values

    def ema(values: List[torch.Tensor]) -> Dict[str, Any]:
        return {
            "decay": 0.9999,
            "min_decay": 0.0,
            "optimization_step": 0,
            "update_after_step": 0,
            "use_ema_warmup": False,
            "inv_gamma": 1.0,
            "power": 0.99,
            "shadow_params": values,
        }

    payload = {
        OFFICIAL_ENCODER_KEY: ema(shadow(_official_parameters(net.encoder))),
        OFFICIAL_DECODER_KEYS[0]: ema(shadow(_official_parameters(net.decoder, TrajectoryDecoder.EXTRA_PREFIXES))),
    }
    return _atomic_save(payload, path)
