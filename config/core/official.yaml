# The published FlowDrive* step (the released configuration of the official planner), one preset away from the
# default: `flowdrive simulate --core official`, or `core@planner.flow_drive_star.core=official` in the devkit.
# It starts from default.yaml and pins every setting that an ablation may change in the default (docs/results.md,
# "Pipeline changes"); while a pinned value equals the default, the two presets plan identically.
defaults:
  - default
  - _self_
keep_previous_plan: false
network_interval_steps: 1
brake_candidate: false
idm_candidates:
  enabled: false
  proposals:
    lateral_offsets_m: [0.0, -1.0, 1.0]
route_copies:
  num_copies: 0
route_priority:
  below_speed_mps: null
sampling:                             # schedule stays the default's (uniform; imported official weights want official)
  num_steps: 8
  candidate_mode: independent
  guidance:
    lateral_offsets_m: [0.0, 6.5, -6.5, 12.5, -12.5]
    longitudinal_factors: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    injection_times: [0.5]
    speed_attenuation: true
    attenuation_gain: 0.3
    attenuation_speed_mps: 10.0
scorer:
  mode: default
  emergency_brake_time_s: 2.0
  emergency_brake_max_speed_mps: 5.0
  driven_comfort: false
  rank_failed: false
  ttc_margin_m: 0.0
forecast:
  drivable_radius_m: null
  decelerating_agents: false
  map_drivable_area: false
