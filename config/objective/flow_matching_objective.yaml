# The rectified-flow loss of model=flow_drive_model
# (flowdrive_planner.nuplan.training.flow_objective.FlowMatchingObjective), the same loss as our trainer
# (augmentation, official time grid, plain MSE on normalized (x, y, cos, sin)).
# A devkit `objective` entry: select with objective=[flow_matching_objective]; override as
# objective.flow_matching_objective.<key>=<value>. The devkit adds scenario_type_loss_weighting.
flow_matching_objective:
  _target_: flowdrive_planner.nuplan.training.flow_objective.FlowMatchingObjective
  _convert_: all
  weight: 1.0                      # [-] factor on the loss
  time_sampling: grid              # grid (official: t = k / time_scale, k uniform in 0..time_scale-1) | uniform
  seed: 0                          # [-] seed of the noise / time / augmentation streams (per rank)
  augmentation:                    # training batches only (flowdrive_planner.training.augmentation.AugmentationConfig)
    enabled: true                  # false: no ego-state augmentation
    probability: 0.8               # [-] chance that an eligible sample is perturbed
    min_speed_mps: 2.0             # [m/s] only samples with |vx| >= this are eligible
    # noise bounds on (x [m], y [m], yaw [rad], vx [m/s], vy [m/s], ax [m/s^2], ay [m/s^2], steering [rad],
    # yaw rate [rad/s])
    low:  [0.0, -0.75, -0.35, -1.0, -0.5, -0.2, -0.1, 0.0, 0.0]
    high: [0.0,  0.75,  0.35,  1.0,  0.5,  0.2,  0.1, 0.0, 0.0]
    noise: uniform                 # uniform | truncated_gaussian
    max_yaw_rate: 0.85             # [rad/s] clip of the perturbed yaw rate
    max_steering: 2.0943951023931953  # [rad] 2 pi / 3, clip of the recomputed steering angle
    min_steering_speed_mps: 0.2    # [m/s] slower: steering angle 0
    wheel_base_m: 3.089            # [m] Pacifica wheel base (steering from yaw rate)
    refit_steps: 20                # [poses] future poses replaced by the quintic (t = 0.1 ... 2.0 s)
    heading_target_step: 10        # [-] future index whose direction sets the refit start heading
    dt_s: 0.1                      # [s] between future poses
    signed_acceleration: true      # false: the official |(ax, ay)| as the refit start acceleration
