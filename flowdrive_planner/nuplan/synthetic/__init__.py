"""The embedded world as devkit objects (these modules import the devkit).

``map.SyntheticMap`` (an ``AbstractMap`` over a road network) with the map objects of ``map_objects``,
``scenario.SyntheticScenario`` (an ``AbstractScenario`` over a generated scenario) and
``scenario_builder.SyntheticScenarioBuilder`` (``scenario_builder=synthetic``). This package itself imports nothing.
"""
