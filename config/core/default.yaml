# FlowDriveCore: one planning step (flowdrive_planner.planning.CoreConfig). Defaults = the hybrid step (docs/results.md);
# the published FlowDrive* step is core=official.
# Load with CoreConfig.from_dict(OmegaConf.to_container(cfg, resolve=True)); every field of the dataclasses is listed
# here. The time step is set once, by dt_s: postprocess.dt_s and forecast.dt interpolate it (relative interpolations,
# so they also follow it when this file is composed elsewhere, e.g. at planner.<name>.core).
mode: flowdrive_star                  # flowdrive (1 sample, no guidance) | flowdrive_star (K guided candidates)
horizon_steps: 40                     # [steps] poses after the current one
dt_s: 0.1                             # [s] between poses (the one time step: the sections below follow it)
default_speed_limit_mps: 15.0         # [m/s] post-processing limit where the lane under ego has none
score_single_candidate: false         # flowdrive mode: also score the sample (enables the emergency brake)
require_map: true                     # no lane within map_check_radius_m of ego -> brake plan
require_route: true                   # no route lane in the map view -> brake plan
map_check_radius_m: 50.0              # [m]
keep_previous_plan: false             # offer the last returned plan, re-timed to now, as candidate 0 (scored modes)
network_interval_steps: 1             # [steps] run the network every this many steps; in between, its last samples,
                                      # re-timed and re-anchored at ego, stand in for new ones (planning/sample_reuse.py)
brake_candidate: false                # also score the fallback brake plan, as the last candidate (scored modes)
idm_candidates:                       # PDM-Closed's IDM proposals scored beside the samples (planning/idm_candidates.py)
  enabled: true                       # append them after the sampled candidates and the route copies
  proposals:                          # as planning.IDMProposalConfig (PDM-Closed's values)
    speed_limit_fractions: [0.2, 0.4, 0.6, 0.8, 1.0]  # [-] target speeds / the current lane's speed limit
    fallback_speed_limit_mps: 15.0    # [m/s] where the lane has no limit
    lateral_offsets_m: [0.0]          # [m] offsets of the route centreline (+ = left); PDM-Closed: [0, -1, 1], K = 15
    min_gap_m: 1.0                    # [m] IDM s0
    headway_s: 1.5                    # [s] IDM T
    accel_max_mps2: 1.5               # [m/s^2]
    decel_max_mps2: 3.0               # [m/s^2]
    accel_exponent: 10                # IDM delta
    proposal_steps: ${...horizon_steps}  # [steps] = the top-level horizon_steps
    trajectory_steps: ${...horizon_steps}  # [steps] not used by the core (>= proposal_steps)
    dt_s: ${...dt_s}                  # [s] = the top-level dt_s
    leader_refresh_steps: 2           # [steps] the leader is recomputed every this many steps
route_copies:                         # sampled speed profiles driven along the route centreline (planning/route_copies.py)
  num_copies: 6                       # copies added after the sampled candidates (0: off), spread over the distance rank
  blend_time_s: 2.0                   # [s] ego's lateral offset and heading error vanish over the distance of this time
  min_blend_m: 5.0                    # [m] ... or of this distance, whichever is longer
  max_offset_m: 3.0                   # [m] ego farther from the centreline: no copies
  max_heading_error_rad: 0.5          # [rad] clip of ego's heading error at the start of the blend
route_priority:                       # below a speed, drive a route candidate nearly as good as the best (planning/route_priority.py)
  below_speed_mps: null               # [m/s] ego slower than this: copies and IDM proposals first (null: off)
  margin: 0.1                         # [-] a route candidate scoring at least best - margin is driven instead
  sources: [copy, idm]                # candidate sources that count as route candidates
sampling:
  num_steps: 8                        # Euler steps (network velocity calls)
  schedule: uniform                   # uniform | official (the schedule the released weights were sampled with)
  candidate_mode: independent         # independent | branching (one base sample per longitudinal group)
  guidance:
    lateral_offsets_m: [0.0, 6.5, -6.5, 12.5, -12.5]     # [m] end-of-horizon lateral offsets (+ = left)
    longitudinal_factors: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # [-] stretch factors; K = 5 x 6 = 30 candidates
    injection_times: [0.5]            # [-] flow times after which the offsets are injected
    speed_attenuation: true           # scale offsets by 1 - gain * min(speed / attenuation_speed, 1)
    attenuation_gain: 0.3             # [-]
    attenuation_speed_mps: 10.0       # [m/s]
    position_scale_m: 20.0            # [m] normalization std of x and y (offsets are applied in network units)
postprocess:
  smoothing_passes: 4                 # 3-point smoothing passes (official preset "strong"); 0 disables
  max_acceleration_mps2: 2.2          # [m/s^2]
  min_acceleration_mps2: -3.8         # [m/s^2]
  first_step_max_velocity_change_mps2: 3.8  # [m/s^2] bound on the velocity-vector change of the first step
  enforce_speed_limit: true           # cap segment speeds at the lane's speed limit
  recompute_headings: true            # headings from the corrected positions (official: smoothed network headings)
  heading_min_speed_mps: 0.5          # [m/s] slower points keep the previous heading
  dt_s: ${..dt_s}                     # [s] = the top-level dt_s
  min_segment_m: 1.0e-06              # [m] shorter segments have no direction of their own
scorer:
  mode: default                       # default (adds speed limit and red light) | pdm_compat (tuplan_garage)
  progress_weight: 5.0                # [-]
  ttc_weight: 5.0                     # [-]
  comfort_weight: 2.0                 # [-]
  speed_limit_weight: 4.0             # [-] default mode only
  red_light_weight: 8.0               # [-] default mode only
  min_progress_m: 0.1                 # [m] below this best progress every admissible candidate gets EP = 1
  direction_compliance_m: 2.0         # [m] wrong-way stretch still fully compliant
  direction_violation_m: 6.0          # [m] wrong-way stretch from which DDC = 0
  collision_stopped_speed_mps: 0.05   # [m/s] ego at most this fast: a collision is not its fault
  static_collision_score: 0.5         # [-] NC after an at-fault hit of a static object
  ttc_offsets_steps: [0, 3, 6, 9]     # [steps] TTC projections (0 .. 0.9 s)
  ttc_stopped_speed_mps: 0.005        # [m/s] slower steps are skipped by TTC
  ttc_margin_m: 0.0                   # [m] TTC tests the ego box grown by this on every side (PDM: 0)
  max_overspeed_mps: 2.23             # [m/s] mean overspeed at which the speed-limit term reaches 0
  emergency_brake_time_s: 2.0         # [s] brake if the best candidate collides this soon ...
  emergency_brake_max_speed_mps: 5.0  # [m/s] ... and ego is at most this fast
  driven_comfort: true                # comfort also checks the closed-loop metric on the drive so far + candidate
  rank_failed: false                  # every score 0: drive the candidate that stays on-road, collision-free longest
  comfort:                            # the six nuPlan comfort bounds (+ yaw rate)
    min_lon_acceleration: -4.05       # [m/s^2]
    max_lon_acceleration: 2.4         # [m/s^2]
    max_abs_lat_acceleration: 4.89    # [m/s^2]
    max_abs_jerk: 8.37                # [m/s^3]
    max_abs_lon_jerk: 4.13            # [m/s^3]
    max_abs_yaw_acceleration: 1.93    # [rad/s^2]
    max_abs_yaw_rate: 0.95            # [rad/s]
forecast:
  map_radius_m: 50.0                  # [m] around the ego box centre
  max_vehicles: 50                    # nearest vehicles kept
  max_pedestrians: 25
  max_bicycles: 10
  max_static: 50
  num_steps: 50                       # [steps] forecast length (41 states + the 0.9 s TTC look-ahead)
  hold_steps: 2                       # [steps] footprints recomputed every this many steps
  velocity_direction_min_speed_mps: 0.5  # [m/s] faster agents move along their velocity vector
  stopped_speed_mps: 0.05             # [m/s] slower agents count as stopped
  dt: ${..dt_s}                       # [s] = the top-level dt_s
  centerline_fallback_m: 100.0        # [m] straight centreline ahead of ego when there is no route
  drivable_radius_m: 120.0            # [m] lanes this near the ego box centre are drivable (null: map_radius_m)
  decelerating_agents: true           # braking agents keep their deceleration until they stop (PDM: constant velocity)
  deceleration_window_s: 0.5          # [s] history span the deceleration is measured over
  min_deceleration_mps2: 0.3          # [m/s^2] slower decelerations count as constant velocity
  map_drivable_area: true             # the map's drivable areas (roadblocks, junctions) count as on-road (PDM: lanes only)
tracker:                              # LQR + kinematic bicycle (PDM's parameters)
  q_longitudinal: 10.0                # velocity error weight
  r_longitudinal: 1.0                 # acceleration weight
  q_lateral: [1.0, 10.0, 0.0]         # lateral error, heading error, steering angle weights
  r_lateral: 1.0                      # steering-rate weight
  tracking_horizon: 10                # [steps] LQR look-ahead
  jerk_penalty: 0.0001                # velocity-fit regulariser
  curvature_rate_penalty: 0.01        # curvature-fit regulariser
  initial_curvature_penalty: 1.0e-10  # keeps the curvature fit regular at zero speed
  stopping_gain: 0.5                  # [1/s] P gain of the stopping controller
  stopping_velocity: 0.2              # [m/s] below this the stopping controller acts
  max_steering_angle: 1.0471975511965976  # [rad] pi / 3
  accel_time_constant: 0.2            # [s] first-order lag of the acceleration command
  steering_angle_time_constant: 0.05  # [s] first-order lag of the steering command
  velocity_regularizer: pdm           # pdm (tuplan_garage's batch tracker) | devkit (true jerk penalty)
fallback:
  deceleration_mps2: 3.0              # [m/s^2] brake plan
  emergency_deceleration_mps2: 4.0    # [m/s^2] scorer's emergency brake
  max_path_offset_m: 3.0              # [m] farther from the lane/route path: brake straight ahead
  max_path_heading_error_rad: 0.5     # [rad] more misaligned with the path: brake straight ahead
  heading_blend_m: 5.0                # [m] arc length over which the heading blends into the path tangent
budget:                               # step-time guard (planning/budget.py): over budget, the next steps sample less
  step_budget_s: null                 # [s] per-step budget; null: guard off (1.0 for the devkit submission server)
  trigger_share: 0.8                  # [-] a step over this share of the budget: next steps one level down
  recover_share: 0.5                  # [-] a step under this share of the budget counts towards recovery
  recover_after_steps: 20             # [steps] this many such steps in a row: one level back up (0: never)
  levels:                             # in order; each caps the configured values (null: keep them)
    - noises_per_offset: 3            # first 3 longitudinal factors x 5 offsets: K = 15
      num_steps: null
    - noises_per_offset: 1            # K = 5 (one noise per lateral offset)
      num_steps: null
    - noises_per_offset: 1            # K = 5
      num_steps: 4                    # Euler steps 8 -> 4
