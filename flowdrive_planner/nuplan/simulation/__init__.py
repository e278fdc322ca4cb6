"""The planner for the devkit's ``run_simulation`` and submission server (these modules import the devkit).

``planner.FlowDrivePlanner`` (an ``AbstractPlanner``); ``convert`` (devkit inputs ->
:class:`~flowdrive_planner.scene.Scene`, with ``maps`` and ``route``); ``trajectory`` (a plan -> devkit ``EgoState``
objects); ``ego_fallback`` (the last finite ego state a failed step brakes from, the stationary last resort);
``lightning_checkpoint`` (the ``run_training`` checkpoints the planner loads, no devkit import; the training
wrapper writes them). This package itself imports nothing.
"""
