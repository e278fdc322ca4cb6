"""nuPlan feature builders of the FlowDrive inputs (installed as ``flowdrive_planner.feature_builders``).

Three devkit ``AbstractFeatureBuilder`` subclasses, each with its own cacheable ``AbstractModelFeature``:

- :mod:`.neighbor_agents`: ``NeighborAgentsFeatureBuilder`` -> ``NeighborAgentsFeature`` (``ego_current_state``,
  ``neighbor_agents_past``);
- :mod:`.static_objects`: ``StaticObjectsFeatureBuilder`` -> ``StaticObjectsFeature`` (``static_objects``);
- :mod:`.lanes`: ``LanesFeatureBuilder`` -> ``LanesFeature`` (``lanes``, ``route_lanes`` and their side arrays).

They share :mod:`.scene_source` (devkit inputs -> ``Scene``, once per scenario or step), :mod:`.array_feature` and
:mod:`.scene_feature_builder`; :mod:`.network_input` lists the three for a model and assembles the network input.
The submodules import the devkit; this package itself imports nothing, so it loads without the devkit.
"""
