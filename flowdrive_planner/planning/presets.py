"""Named planner-step settings: the YAML presets of ``config/core/`` (``default``, ``official``, ...) plus dotted
overrides, composed into a :class:`~flowdrive_planner.planning.core.CoreConfig`.

A preset either lists every field (``default.yaml``) or starts from other presets of the group with a Hydra
defaults list and pins what it changes::

    defaults:
      - default
      - _self_
    sampling:
      num_steps: 8

The same files work as the devkit planner's Hydra group (``core@planner.flow_drive_star.core=official``).
Overrides are OmegaConf dotlist entries (``sampling.num_steps=4``) applied last; interpolations (``dt_s``) are
resolved after merging.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, cast

from omegaconf import DictConfig, OmegaConf

from flowdrive_planner.config_files import config_file
from flowdrive_planner.planning.core import CoreConfig

__all__ = ["compose_core_mapping", "load_core_config"]

_GROUP = "core"


def _preset_path(preset: str) -> Path:
    """A YAML path as given, or the preset of that name in ``config/core/``."""
    path = Path(preset).expanduser()
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"core preset: no file {str(path)!r}")
        return path
    return config_file(_GROUP, preset)


def _composed(path: Path, seen: List[Path]) -> DictConfig:
    if path in seen:
        raise ValueError(f"core preset {path.name}: its defaults list loops through {[p.name for p in seen]}")
    node = OmegaConf.load(path)
    if not isinstance(node, DictConfig):
        raise ValueError(f"core preset {path.name}: expected a mapping, got a list")
    defaults = node.pop("defaults", None)
    if defaults is None:
        return node
    parts: List[DictConfig] = []
    for entry in defaults:
        if entry == "_self_":
            parts.append(node)
        elif isinstance(entry, str):
            parts.append(_composed(_preset_path(str(Path(path).parent / f"{entry}.yaml")), [*seen, path]))
        else:
            raise ValueError(f"core preset {path.name}: defaults entries are preset names or _self_, got {entry!r}")
    if not any(entry == "_self_" for entry in defaults):
        parts.append(node)  # Hydra's rule: without _self_ the file's own keys come last
    return cast(DictConfig, OmegaConf.merge(*parts))


def compose_core_mapping(preset: str = "default", overrides: Sequence[str] = ()) -> Dict[str, Any]:
    """The resolved plain mapping of ``preset`` (a name in ``config/core/`` or a YAML path) with ``overrides``.

    Raises:
        ValueError: an unknown preset, a malformed override (``key=value`` expected) or a bad defaults list.
    """
    node = _composed(_preset_path(preset), [])
    bad = [item for item in overrides if "=" not in item or not item.split("=", 1)[0].strip()]
    if bad:
        raise ValueError(f"core overrides: expected key=value entries (e.g. sampling.num_steps=4), got {bad}")
    if overrides:
        node = cast(DictConfig, OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides))))
    return cast(Dict[str, Any], OmegaConf.to_container(node, resolve=True))


def load_core_config(preset: str = "default", overrides: Sequence[str] = (), mode: Optional[str] = None) -> CoreConfig:
    """:class:`CoreConfig` of ``preset`` with ``overrides``; ``mode`` (if given) replaces the preset's mode.

    Raises:
        ValueError: as :func:`compose_core_mapping`, or an unknown or ill-typed field (named).
    """
    values = compose_core_mapping(preset, overrides)
    if mode is not None:
        values["mode"] = mode
    return CoreConfig.from_dict(values)
