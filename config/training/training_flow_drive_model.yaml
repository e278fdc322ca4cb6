# @package _global_
# The devkit's run_training experiment for FlowDrive: `+training=training_flow_drive_model` (the devkit's
# +training=training_<model> pattern; needs hydra.searchpath=[pkg://flowdrive_planner.config, ...]).
# Not one of our own trainer's configs (small_cpu.yaml, paper.yaml): this file is read by the devkit's hydra only.
# Commands and outputs: docs/nuplan_training.md. Units in the comments.
job_name: flow_drive_model
py_func: train
objective_aggregate_mode: mean     # one objective

defaults:
  - override /data_augmentation:   # none: the objective augments the ego state itself (our trainer's augmentation)
  - override /objective:
      - flow_matching_objective
  - override /splitter: nuplan     # splitter=synthetic for scenario_builder=synthetic
  - override /model: flow_drive_model
  - override /scenario_filter: training_scenarios
  - override /training_metric: no_training_metrics  # the displacement metrics need model.sample_in_training=true
  - override /optimizer: adamw
  - override /callbacks:
      - learning_rate_monitor_callback
      - model_checkpoint_callback
      - time_logging_callback
      - flow_drive_ema_callback
      - safe_checkpoint_callback

optimizer:                         # our trainer's AdamW (config/training/small_cpu.yaml); the devkit scales lr for DDP
  lr: 5.0e-4                       # [-] learning rate
  weight_decay: 1.0e-5             # [-]
  betas: [0.9, 0.999]              # [-]

lightning:
  trainer:
    params:
      precision: 32                # fp32 as the official training (the devkit's default 16 on GPU)
      amp_level: null              # apex only (the devkit's O2 is an error from Lightning 1.5 on; unused at fp32)
      gradient_clip_val: 5.0       # [-] global gradient-norm clip (official)
      gradient_clip_algorithm: norm
