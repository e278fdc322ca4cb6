# FlowDrive* as a nuPlan planner: K = 30 moderated-guidance flow samples plus the hybrid step's 6 route copies and
# 5 IDM proposals, scored PDM-style, best one driven (core=official: the published step, the 30 samples alone).
# Select with `planner=flow_drive_star` and hydra.searchpath=[pkg://flowdrive_planner.config, ...] (docs/nuplan.md).
# nuPlan instantiates every top-level entry under cfg.planner; override as planner.flow_drive_star.<key>=<value>,
# e.g. planner.flow_drive_star.core.sampling.num_steps=4. Units in the comments.
defaults:
  - /core@flow_drive_star.core: default  # the planner-step settings, config/core/default.yaml (its mode: `mode` below)
  - _self_

flow_drive_star:
  _target_: flowdrive_planner.nuplan.simulation.planner.FlowDrivePlanner
  _convert_: all
  checkpoint_path: null           # FlowDrive checkpoint (checked in initialize()); null: the embedded model
  checkpoint_format: flowdrive    # flowdrive (flowdrive train) | official (released .pth) | lightning (run_training)
  mode: flowdrive_star            # flowdrive_star (guided candidates, scored) | flowdrive (one sample); sets core.mode
  device: cpu                     # cpu | cuda | cuda:N | auto
  num_threads: 1                  # torch CPU threads per worker process (null: torch's default, every core)
  output_horizon_s: 8.0           # [s] returned trajectory; > 4 s is extended at constant velocity (4.0 = official)
  seed: 0                         # [-] sampling noise of step i uses seed * 1000003 + i
  random_weights: false           # true with checkpoint_path null: untrained network (smoke tests only)
  planner_name: null              # name results are filed under (null: flow_drive_star)
  features: null                  # FeatureConfig overrides (null: the released layout, docs/features.md)
  conversion:                     # devkit -> Scene (flowdrive_planner.nuplan.simulation.convert.ConversionConfig)
    map_radius_m: 100.0           # [m] half-size of the map query window around the rear axle
    history_frames: 21            # [frames] ego / agent history, current included (2 s at 10 Hz)
    past_time_horizon_s: 2.0      # [s] history asked from a scenario (feature caching)
    keep_yellow_lights: false     # false: YELLOW -> UNKNOWN, like the devkit encoding the weights were trained on
    route_correction: true        # repair the mission route (dedupe, start at ego, fill gaps, cut loops)
    reroute_when_off_route: true  # repair again when no lane under ego is on the route
    off_route_radius_m: 0.5       # [m] lanes this close to the rear axle are "under ego"
    drivable_area: true           # convert roadblock / connector / car-park polygons (rendering, map_drivable_area)
    route:
      search_radius_m: 1.0        # [m] roadblocks this close to the rear axle are candidates for ego's block
      max_heading_error_rad: 0.7853981633974483  # [rad] pi / 4, ego heading vs the nearest baseline direction
      max_displacement_m: 3.0     # [m] ego rear axle vs the nearest baseline point
      backward_depth: 15          # [blocks] backward search from the first route block
      forward_depth: 30           # [blocks] forward search from ego's block to the first three route blocks
      gap_depth: 30               # [blocks] search between two unlinked consecutive route blocks
      loop_overlap_m2: 1.0        # [m^2] roadblock-connector overlap that marks a loop
