"""The network shipped inside the package: a small FlowDrive trained on the embedded world only.

It lets a fresh install plan without training or downloads (``flowdrive simulate --planner flowdrive_star``, and
``planner=flow_drive_star`` in the devkit when no checkpoint is given). It has never seen nuPlan data: for nuPlan
use a network trained on nuPlan (``checkpoint_path=...``). How it was built, and how to rebuild it: ``docs/training.md``
("The embedded model").
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["EMBEDDED_MODEL", "embedded_checkpoint"]

EMBEDDED_MODEL = "flowdrive_synthetic.pt"  # a save_checkpoint file (EMA weights, the small_cpu network)


def embedded_checkpoint() -> Path:
    """Path of the shipped checkpoint.

    Raises:
        FileNotFoundError: the file is missing from this installation (the message says how to rebuild it).
    """
    path = Path(__file__).resolve().parent / EMBEDDED_MODEL
    if not path.is_file():
        raise FileNotFoundError(
            f"the embedded model {path} is missing from this installation; rebuild it "
            "(docs/training.md, 'The embedded model') or pass a checkpoint"
        )
    return path
