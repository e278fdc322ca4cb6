"""Launcher of the devkit's ``run_training`` with our configs, for the devkit's Lightning pin and for Lightning 2.x.

``python -m flowdrive_planner.nuplan.train <hydra overrides>`` runs the devkit's
``nuplan/planning/script/run_training.py`` ``main`` (its config path and ``default_training``) with the given
overrides, plus our config search path (``pkg://flowdrive_planner.config`` and the devkit's two entries) unless an
override sets ``hydra.searchpath`` itself. Per installed pytorch-lightning:

- **< 1.6** (the devkit's pin 1.3.8): the devkit's own trainer builder. On Python >= 3.11 the launcher first puts
  back the pre-3.11 f-string format of ``LightningEnum`` (Python 3.11 formats str-mixin enums by name, and these
  Lightning versions build attribute names such as ``_has_setup_fit`` that way).
- **>= 2.0**: the devkit's trainer builder is replaced by
  :func:`flowdrive_planner.nuplan.training.lightning2_trainer.build_lightning2_trainer`, and the devkit
  ``DataModule.transfer_batch_to_device`` accepts the ``dataloader_idx`` that 2.x passes.
- **1.6 - 1.x**: refused with a clear error (the devkit's ``DDPPlugin(num_nodes=...)`` fails there; not mapped).

The patches apply only for the duration of :func:`run_devkit_training` and are undone afterwards.
"""

from __future__ import annotations

import contextlib
import logging
import re
import sys
from typing import Any, Callable, Iterator, List, Optional, Sequence, Tuple

logger = logging.getLogger(__name__)

DEVKIT_TRAINING_SEARCHPATH = (
    "hydra.searchpath=[pkg://flowdrive_planner.config, pkg://nuplan.planning.script.config.common, "
    "pkg://nuplan.planning.script.experiments]"
)

VersionTuple = Tuple[int, ...]


def version_tuple(text: str) -> VersionTuple:
    """The leading release numbers of a version string: ``"2.6.6"`` -> (2, 6, 6), ``"1.3.8.post1"`` -> (1, 3, 8),
    ``"2.1.0rc1"`` -> (2, 1, 0).

    Raises:
        ValueError: when ``text`` does not start with a number.
    """
    numbers: List[int] = []
    for part in text.strip().split("."):
        match = re.match(r"\d+", part)
        if match is None:
            break
        numbers.append(int(match.group()))
        if match.end() != len(part):
            break
    if not numbers:
        raise ValueError(f"not a version: {text!r}")
    return tuple(numbers)


def needs_enum_format_fix(lightning: VersionTuple, python: VersionTuple) -> bool:
    """Whether Lightning's enums need the pre-3.11 f-string format: Lightning < 1.6 on Python >= 3.11."""
    return lightning < (1, 6) and python >= (3, 11)


def uses_lightning2_trainer(lightning: VersionTuple) -> bool:
    """Whether the devkit's trainer builder is replaced (Lightning >= 2.0), else the devkit's own is used.

    Raises:
        RuntimeError: for Lightning 1.6 - 1.x, which neither the devkit's builder nor the 2.x one supports.
    """
    if lightning >= (2,):
        return True
    if lightning >= (1, 6):
        raise RuntimeError(
            f"pytorch-lightning {'.'.join(map(str, lightning))} cannot run the devkit's run_training: use the "
            "devkit's pin (1.3.8; < 1.6 works) or pytorch-lightning >= 2.0 (docs/nuplan_training.md)"
        )
    return False


def with_search_path(overrides: Sequence[str]) -> List[str]:
    """The overrides plus :data:`DEVKIT_TRAINING_SEARCHPATH`, unless one of them sets ``hydra.searchpath``."""
    result = list(overrides)
    if not any(item.lstrip("+~").startswith("hydra.searchpath=") for item in result):
        result.append(DEVKIT_TRAINING_SEARCHPATH)
    return result


def _enum_value_format(self: Any, spec: str) -> str:
    """``format(member, spec)`` of a str-mixin enum as before Python 3.11: the value, not ``Class.NAME``."""
    return format(self.value, spec)


@contextlib.contextmanager
def _patched(owner: Any, name: str, value: Any) -> Iterator[None]:
    """Set ``owner.name = value`` for the duration of the block, then restore the previous attribute."""
    had = name in vars(owner) if isinstance(owner, type) else hasattr(owner, name)
    previous = getattr(owner, name, None)
    setattr(owner, name, value)
    try:
        yield
    finally:
        if had:
            setattr(owner, name, previous)
        else:
            delattr(owner, name)


def _transfer_with_dataloader_index(original: Callable[..., Any]) -> Callable[..., Any]:
    """The devkit DataModule's ``transfer_batch_to_device(batch, device)`` accepting 2.x's ``dataloader_idx``."""

    def transfer_batch_to_device(self: Any, batch: Any, device: Any, dataloader_idx: int = 0) -> Any:
        return original(self, batch, device)

    return transfer_batch_to_device


@contextlib.contextmanager
def devkit_training_patches(lightning: VersionTuple, python: VersionTuple) -> Iterator[List[str]]:
    """Apply what the devkit's training code needs under this Lightning / Python pair; yields the names of the
    patches applied (empty for the devkit's own setup: Lightning < 1.6 on Python < 3.11). Undone on exit."""
    applied: List[str] = []
    with contextlib.ExitStack() as stack:
        if needs_enum_format_fix(lightning, python):
            from pytorch_lightning.utilities.enums import LightningEnum

            stack.enter_context(_patched(LightningEnum, "__format__", _enum_value_format))
            applied.append("LightningEnum.__format__")
        if uses_lightning2_trainer(lightning):
            import nuplan.planning.training.experiments.training as devkit_training
            from nuplan.planning.training.data_loader.datamodule import DataModule

            from flowdrive_planner.nuplan.training.lightning2_trainer import build_lightning2_trainer

            stack.enter_context(_patched(devkit_training, "build_trainer", build_lightning2_trainer))
            original = DataModule.transfer_batch_to_device
            stack.enter_context(
                _patched(DataModule, "transfer_batch_to_device", _transfer_with_dataloader_index(original))
            )
            applied += ["build_trainer", "DataModule.transfer_batch_to_device"]
        yield applied


def installed_lightning_version() -> VersionTuple:
    """The installed pytorch-lightning's version."""
    import pytorch_lightning

    return version_tuple(pytorch_lightning.__version__)


def run_devkit_training(overrides: Sequence[str]) -> None:
    """Run the devkit's ``run_training`` ``main`` (hydra) with ``overrides`` plus our search path, under
    :func:`devkit_training_patches` for the installed Lightning and Python."""
    from nuplan.planning.script import run_training

    lightning = installed_lightning_version()
    arguments = with_search_path(overrides)
    saved_argv = sys.argv
    with devkit_training_patches(lightning, tuple(sys.version_info[:2])) as applied:
        logger.info("pytorch-lightning %s; patches: %s", ".".join(map(str, lightning)), ", ".join(applied) or "none")
        sys.argv = [run_training.__file__, *arguments]
        try:
            run_training.main()
        finally:
            sys.argv = saved_argv


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Command-line entry: ``python -m flowdrive_planner.nuplan.train <hydra overrides>``."""
    run_devkit_training(sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    main()
