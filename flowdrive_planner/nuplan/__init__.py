"""nuPlan devkit adapters, one subpackage per concern (these modules import the devkit):

- :mod:`flowdrive_planner.nuplan.simulation`: ``run_simulation`` and the submission server, the planner
  ``FlowDrivePlanner`` with the devkit -> scene conversion, route repair and the plan -> devkit states conversion;
- :mod:`flowdrive_planner.nuplan.synthetic`: the embedded world as devkit objects (map, scenarios, scenario builder);
- :mod:`flowdrive_planner.nuplan.training`: ``run_training``, the model wrapper ``FlowDriveModel``, its objective,
  callbacks and splitter (over the feature builders of :mod:`flowdrive_planner.feature_builders`).

Layers: ``simulation`` and ``synthetic`` import neither each other nor ``training`` or the feature builders; the
feature builders import ``simulation``; ``training`` imports both. Import the modules directly
(``flowdrive_planner.nuplan.simulation.planner.FlowDrivePlanner``); the packages themselves import nothing, so they
can be listed and inspected without the devkit installed. See ``docs/nuplan.md``.
"""
