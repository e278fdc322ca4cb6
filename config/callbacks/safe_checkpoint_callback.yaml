# Lightning 2.x checkpoints loadable with torch.load(weights_only=True) (planner=flow_drive, the devkit's
# ml_planner): pickled objects in the hyper-parameters are replaced by plain values
# (flowdrive_planner.nuplan.training.safe_checkpoint_callback.SafeCheckpointCallback; no effect under Lightning 1.x).
safe_checkpoint_callback:
  _target_: flowdrive_planner.nuplan.training.safe_checkpoint_callback.SafeCheckpointCallback
  _convert_: all
