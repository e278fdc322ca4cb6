"""FlowDrive in the devkit's ``run_training`` (these modules import the devkit and Lightning).

``model_wrapper.FlowDriveModel`` (a ``TorchModuleWrapper`` over the three feature builders of
:mod:`flowdrive_planner.feature_builders`), ``flow_objective.FlowMatchingObjective``, the callbacks
``ema_callback.FlowDriveEMACallback`` and ``safe_checkpoint_callback.SafeCheckpointCallback``, and
``splitter.FractionSplitter``. This package itself imports nothing.
"""
