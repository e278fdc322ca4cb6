# EMA of the FlowDrive weights during run_training
# (flowdrive_planner.nuplan.training.ema_callback.FlowDriveEMACallback).
# A devkit `callbacks` entry; the EMA travels in the model's extra state, so every checkpoint holds it and
# planner=flow_drive (checkpoint_format: lightning) plans with it.
flow_drive_ema_callback:
  _target_: flowdrive_planner.nuplan.training.ema_callback.FlowDriveEMACallback
  _convert_: all
  max_decay: 0.9999                # [-] decay bound (official); the warm-up rule is min((1 + u) / (10 + u), max_decay)
  min_decay: 0.0                   # [-] lower bound of the warm-up decay
  schedule: warmup                 # warmup (official effective rule) | constant (decay = max_decay)
  evaluate_with_ema: true          # validate (loss/val_loss, best-model checkpoint) with the EMA weights
