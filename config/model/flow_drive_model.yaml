# FlowDrive as a devkit TorchModuleWrapper (flowdrive_planner.nuplan.training.model_wrapper.FlowDriveModel) for the
# devkit's run_training (`+training=training_flow_drive_model`, or `model=flow_drive_model` in an experiment of your
# own) and its ml_planner. Search path: hydra.searchpath=[pkg://flowdrive_planner.config, ...] (docs/nuplan.md).
# Override as model.<key>=<value>, e.g. model.network.hidden_dim=96. Units in the comments.
# Its feature builders (flowdrive_planner.feature_builders, built from `features` and `conversion` below, one scene
# conversion shared by the three): flow_drive_neighbor_agents (NeighborAgentsFeatureBuilder: ego_current_state,
# neighbor_agents_past), flow_drive_static_objects (StaticObjectsFeatureBuilder: static_objects), flow_drive_lanes
# (LanesFeatureBuilder: lanes, route_lanes and their side arrays). Target builder: the devkit's
# EgoTrajectoryTargetBuilder (trajectory).
_target_: flowdrive_planner.nuplan.training.model_wrapper.FlowDriveModel
_convert_: all

# Target and output poses: the devkit's EgoTrajectoryTargetBuilder (ego rear-axle frame of the current state).
# Must be the network's horizon at 0.1 s (anything else is an error).
future_trajectory_sampling:
  _target_: nuplan.planning.simulation.trajectory.trajectory_sampling.TrajectorySampling
  _convert_: all
  num_poses: ${model.network.horizon}  # [poses] after the current state (40 = 4 s)
  interval_length: 0.1                 # [s] between poses

network:                           # flowdrive_planner.model.ModelConfig (defaults: the official 5,533,316 parameters)
  hidden_dim: 192                  # [-] D, token width of the encoder output and the decoder
  num_heads: 6                     # [-] attention heads (encoder fusion, decoder self- and cross-attention)
  encoder_depth: 3                 # [blocks] Mixer blocks per branch and self-attention fusion blocks
  decoder_depth: 3                 # [blocks] DiT blocks
  mixer_token_dim: 64              # [-] Mixer token axis after projecting the history frames / lane points
  mixer_channel_dim: 128           # [-] Mixer channel width
  mlp_ratio: 4.0                   # [-] fusion and DiT MLP hidden width = mlp_ratio * D
  dropout: 0.1                     # [-] every dropout (encoder MLPs, attention weights)
  drop_path: 0.1                   # [-] stochastic depth of the fusion blocks
  time_frequency_dim: 256          # [-] sinusoidal time-embedding width
  horizon: 40                      # [poses] T future poses, 0.1 s apart
  action_dim: 4                    # [-] (x, y, cos, sin) per pose (must be 4)
  time_scale: 2000.0               # [-] the time embedding receives t * time_scale (official: 2000 training steps)
  num_agents: 32                   # [rows] Na neighbour slots (= features.num_agents)
  history: 21                      # [frames] H neighbour frames, 2 s at 10 Hz + current (= features.history_frames)
  num_static: 5                    # [rows] Ns static-object slots (= features.num_static)
  num_lanes: 70                    # [rows] Nl lane slots (= features.num_lanes)
  lane_points: 20                  # [points] P per lane polyline (= features.lane_points)
  decoder_sees_ego_kinematics: false  # opt-in deviation: ego (vx, vy, ax, ay) in the adaLN condition
  adaln_zero_init: false           # opt-in deviation: zero-initialised adaLN and final projection
  cross_attention_residual: false  # opt-in deviation: residual around the decoder cross-attention
  first_token_always_valid: false  # true: the official quirk (first neighbour slot always counts as valid)

features:                          # flowdrive_planner.features.FeatureConfig of the feature builders (released layout)
  num_agents: ${model.network.num_agents}        # [rows] neighbours kept, nearest first
  history_frames: ${model.network.history}       # [frames] per neighbour, current included
  num_static: ${model.network.num_static}        # [rows] static objects kept, nearest first
  max_ped_bike: 10                 # [rows] pedestrians + bicycles admitted first when there are more than num_agents
  num_lanes: ${model.network.num_lanes}          # [rows] lanes kept, nearest first
  lane_points: ${model.network.lane_points}      # [points] per resampled lane polyline
  num_route_lanes: 25              # [rows] route lanes kept
  map_radius: 100.0                # [m] lane query radius around the ego rear axle
  max_yaw_rate: 0.95               # [rad/s] bound on the ego yaw-rate feature
  max_steering_angle: 2.0943951023931953  # [rad] 2 pi / 3, bound on the ego steering-angle feature
  min_speed_for_yaw_rate: 0.2      # [m/s] below this |vx| the yaw rate and steering angle are 0
  official_is_route: false         # true: the official lanes_is_route (only the first num_route_lanes route lanes)

conversion:                        # devkit -> Scene (flowdrive_planner.nuplan.simulation.convert.ConversionConfig)
  map_radius_m: 100.0              # [m] half-size of the map query window around the rear axle
  history_frames: ${model.network.history}  # [frames] ego / agent history, current included (2 s at 10 Hz)
  past_time_horizon_s: 2.0         # [s] history asked from a scenario (feature caching)
  keep_yellow_lights: false        # false: YELLOW -> UNKNOWN, like the devkit encoding the weights were trained on
  route_correction: true           # repair the mission route (dedupe, start at ego, fill gaps, cut loops)
  reroute_when_off_route: true     # repair again when no lane under ego is on the route
  off_route_radius_m: 0.5          # [m] lanes this close to the rear axle are "under ego"
  drivable_area: true              # convert roadblock / connector / car-park polygons (rendering; as the planner)
  route:
    search_radius_m: 1.0           # [m] roadblocks this close to the rear axle are candidates for ego's block
    max_heading_error_rad: 0.7853981633974483  # [rad] pi / 4, ego heading vs the nearest baseline direction
    max_displacement_m: 3.0        # [m] ego rear axle vs the nearest baseline point
    backward_depth: 15             # [blocks] backward search from the first route block
    forward_depth: 30              # [blocks] forward search from ego's block to the first three route blocks
    gap_depth: 30                  # [blocks] search between two unlinked consecutive route blocks
    loop_overlap_m2: 1.0           # [m^2] roadblock-connector overlap that marks a loop

# Eval-mode output (validation metrics, ml_planner): one Euler sample per scene.
sampling_steps: 8                  # [steps] Euler steps (network velocity calls)
sampling_schedule: uniform         # uniform | official (the schedule the released weights were sampled with)
sampling_seed: 0                   # [-] noise seed of the eval-mode sample
sample_in_training: false          # true: also sample in training mode (the devkit's displacement metrics need it)
