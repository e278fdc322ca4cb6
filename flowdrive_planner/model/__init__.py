"""The FlowDrive network: scene encoder, ego-trajectory DiT decoder, checkpoints (ours and the official format)."""

from flowdrive_planner.model.checkpoint import (
    CheckpointContents,
    CheckpointError,
    export_official_checkpoint,
    import_official_checkpoint,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.net import FlowDriveNet, SceneContext

__all__ = [
    "CheckpointContents",
    "CheckpointError",
    "FlowDriveNet",
    "ModelConfig",
    "SceneContext",
    "export_official_checkpoint",
    "import_official_checkpoint",
    "load_checkpoint",
    "read_checkpoint",
    "save_checkpoint",
]
