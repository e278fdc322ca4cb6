# The held-out map style suite of the embedded world (generalisation): the same types and size as synthetic-val
# and synthetic-test, on roads and junctions of the `tight` map style, which no training data is drawn from
# (flowdrive generate refuses it): narrow lanes, tight and frequent curves, skewed junction arms, small corners
# (flowdrive_planner/world/synthetic/map_styles.py). Seeds as in synthetic_val.yaml, from this seed_offset.
name: synthetic-heldout
seed_offset: 2000000000  # above synthetic-test's seeds, and above every training seed (those stay below 1e9)
scenarios_per_type: 10
map_style: tight  # map style of every scenario (default standard)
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
