# A held-out suite of the embedded world: the same types and size as synthetic-val, other seeds. Choose models and
# settings on synthetic-val, then measure once here. Seeds as in synthetic_val.yaml, from this seed_offset.
name: synthetic-test
seed_offset: 1500000000  # above synthetic-val's seeds, and above every training seed (those stay below 1e9)
scenarios_per_type: 10
types:
  - stationary_in_traffic
  - following_lane_with_lead
  - following_lane_without_lead
  - near_multiple_vehicles
  - high_magnitude_speed
  - low_magnitude_speed
  - stopping_with_lead
  - changing_lane
  - starting_straight_traffic_light_intersection_traversal
  - starting_right_turn
  - starting_left_turn
  - traversing_pickup_dropoff
  - waiting_for_pedestrian_to_cross
  - nudging_around_parked_vehicle
  - overtaking_slow_lead
simulation:
  reactive: false  # log-replay agents (CLS-NR); true for IDM agents (CLS-R)
