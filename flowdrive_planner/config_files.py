"""Where the shipped YAML files live: the ``config`` folder, installed as the ``flowdrive_planner.config`` package
(``config/<group>/<name>.yaml``), or the source checkout's ``config/`` beside the package."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import List

__all__ = ["config_file", "config_roots"]


def config_roots() -> List[Path]:
    """The folders searched for shipped YAML files, in order."""
    spec = importlib.util.find_spec("flowdrive_planner.config")
    roots = [Path(p) for p in (spec.submodule_search_locations or [])] if spec is not None else []
    roots.append(Path(__file__).resolve().parents[1] / "config")
    return roots


def config_file(group: str, name: str) -> Path:
    """``<root>/<group>/<name>.yaml`` of the first root that has it; ``-`` in ``name`` reads as ``_``.

    Raises:
        ValueError: no root has the file (the message lists the places looked at).
    """
    file_name = name.replace("-", "_") + ".yaml"
    roots = config_roots()
    for root in roots:
        candidate = root / group / file_name
        if candidate.is_file():
            return candidate
    raise ValueError(
        f"config_file: no {group} named {name!r} (looked for {group}/{file_name} in {[str(r) for r in roots]})"
    )
