# The embedded world's scenarios as devkit scenarios (flowdrive_planner.nuplan.synthetic.scenario, docs/nuplan.md).
# Select with `scenario_builder=synthetic` (and NUPLAN_SIMULATION_ALLOW_ANY_BUILDER=1 for run_simulation); no
# nuPlan data or maps are needed. The devkit's scenario filter narrows the suite further (scenario_types,
# scenario_tokens, num_scenarios_per_type, limit_total_scenarios); nuPlan log names are ignored.
_target_: flowdrive_planner.nuplan.synthetic.scenario_builder.SyntheticScenarioBuilder
_convert_: all
suite: synthetic-val  # config/suite/<name>.yaml: 15 types x 10 scenarios (seeds fixed there)
per_type: null        # [scenarios] first N of each type (null: all 10)
types: null           # only these scenario types (null: every type of the suite)

defaults:
  # the devkit's Pacifica node (the devkit's configs read ${scenario_builder.vehicle_parameters}); the synthetic
  # logs are generated with the same geometry
  - vehicle_parameters: nuplan_vehicle_parameters
