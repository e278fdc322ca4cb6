# FlowDrive training as published (flowdrive_planner.training.config.TrainingConfig); every field is listed.
# Launch on one node with 8 GPUs:
#   torchrun --nproc_per_node 8 -m flowdrive_planner.training --config config/training/paper.yaml \
#     data.path=/data/flowdrive_npz loop.output_dir=runs/paper
# Global batch = batch_size x processes x grad_accum_steps = 350 x 8 x 1 = 2800 (official target).
data:
  path: ""                      # export folder / index.json, official .npz folder or scenarios_training.json
  balance: cluster              # none | scenario | cluster (the paper's cluster-based balancing)
  clusters_path: null           # k-means model (.npz/.json); null: fit on the training set -> <output_dir>/clusters.npz
  num_clusters: 20              # [-] K
  cluster_seed: 42              # [-] k-means seed (official)
  num_workers: 16               # [-] DataLoader workers per process (official 16)
  max_open_shards: 4            # [-] memory-mapped shards open per worker
model: {}                       # ModelConfig fields; {} = the official network (5,533,316 parameters)
augmentation:
  enabled: true
  probability: 0.8              # [-] official
  min_speed_mps: 2.0            # [m/s] only |vx| >= this is perturbed
  low:  [0.0, -0.75, -0.35, -1.0, -0.5, -0.2, -0.1, 0.0, 0.0]  # x [m], y [m], yaw [rad], vx, vy [m/s], ax, ay [m/s^2], steering [rad], yaw rate [rad/s]
  high: [0.0,  0.75,  0.35,  1.0,  0.5,  0.2,  0.1, 0.0, 0.0]
  noise: uniform                # uniform | truncated_gaussian
  max_yaw_rate: 0.85            # [rad/s]
  max_steering: 2.0943951023931953  # [rad] 2 pi / 3
  min_steering_speed_mps: 0.2   # [m/s]
  wheel_base_m: 3.089           # [m] Pacifica
  refit_steps: 20               # [poses] quintic refit of t = 0.1 ... 2.0 s
  heading_target_step: 10       # [pose index] start heading = direction to the pose at t = 1.1 s
  dt_s: 0.1                     # [s]
  signed_acceleration: true     # false: official |(ax, ay)| start acceleration
optim:
  lr: 5.0e-4                    # peak learning rate (official: 2e-4 x 2800 / 1536 = 3.65e-4)
  weight_decay: 1.0e-5
  betas: [0.9, 0.999]
  eps: 1.0e-8
  warmup_steps: 1500            # [optimizer steps] (official: 1500 // grad_accum)
  min_lr_ratio: 0.0             # [-] cosine decays to 0
  grad_clip_norm: 5.0           # global L2 norm
  ema_max_decay: 0.9999
  ema_schedule: warmup          # decay min((1 + u) / (10 + u), 0.9999) (the official effective rule)
loop:
  output_dir: runs/paper
  max_steps: 143000             # [optimizer steps] ~ 400 epochs x 1M samples / 2800 per step
  batch_size: 350               # [samples] per process and micro-batch
  grad_accum_steps: 1
  seed: 33                      # official seed; noise, augmentation and dropout streams also depend on the rank
  time_sampling: grid           # t = k / 2000, k uniform in {0, ..., 1999} (official)
  checkpoint_every: 2000        # [optimizer steps]
  keep_last: 3
  log_every: 100                # [optimizer steps]
  resume: true
  init_checkpoint: null         # a model.pt to start from (fine-tuning); null: fresh weights
  progress: true
  num_threads: null
  device: auto                  # cuda:LOCAL_RANK when available
