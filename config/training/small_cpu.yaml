# A small configuration for training on a 2-core CPU in about an hour (starting point; tune with the ablation).
#   flowdrive train --config config/training/small_cpu.yaml data.path=data/synthetic-train loop.output_dir=runs/cpu
data:
  path: ""
  balance: cluster              # none | scenario | cluster
  clusters_path: null           # null: fit on the training set -> <output_dir>/clusters.npz
  num_clusters: 20
  cluster_seed: 42
  num_workers: 1                # [-] one loader process beside the trainer
  max_open_shards: 4
model:                          # ModelConfig overrides (the rest: official defaults)
  hidden_dim: 96
  num_heads: 4
  encoder_depth: 2
  decoder_depth: 2
  mixer_token_dim: 32
  mixer_channel_dim: 64
  time_frequency_dim: 128
  dropout: 0.0                  # short runs on little data: no dropout
  drop_path: 0.0
augmentation:
  enabled: true
  probability: 0.8
  min_speed_mps: 2.0
  low:  [0.0, -0.75, -0.35, -1.0, -0.5, -0.2, -0.1, 0.0, 0.0]
  high: [0.0,  0.75,  0.35,  1.0,  0.5,  0.2,  0.1, 0.0, 0.0]
  noise: uniform
  max_yaw_rate: 0.85
  max_steering: 2.0943951023931953
  min_steering_speed_mps: 0.2
  wheel_base_m: 3.089
  refit_steps: 20
  heading_target_step: 10
  dt_s: 0.1
  signed_acceleration: true
optim:
  lr: 5.0e-4
  weight_decay: 1.0e-5
  betas: [0.9, 0.999]
  eps: 1.0e-8
  warmup_steps: 200             # [optimizer steps]
  min_lr_ratio: 0.05
  grad_clip_norm: 5.0
  ema_max_decay: 0.999          # shorter run: shorter averaging window
  ema_schedule: warmup
loop:
  output_dir: runs/small_cpu
  max_steps: 4000               # [optimizer steps]
  batch_size: 64                # [samples]
  grad_accum_steps: 1
  seed: 33
  time_sampling: grid
  checkpoint_every: 250         # [optimizer steps]
  keep_last: 3
  log_every: 50
  resume: true
  init_checkpoint: null         # a model.pt to start from (fine-tuning); null: fresh weights
  progress: true
  num_threads: 2
  device: cpu
