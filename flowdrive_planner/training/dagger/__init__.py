"""DAgger for the embedded world (``flowdrive dagger``): the learner drives in closed loop, the expert relabels the
states it reached, the labels join the training data, the learner is fine-tuned, and again.

Import from the submodules (this package file imports nothing):

===========  ==========================================================================================
``relabel``  ``ShadowExpertPlanner``: drives with the learner, records the expert's plan from visited states
``rollout``  ``RolloutConfig``, ``rollout_round``: one round's closed-loop rollouts -> an export folder
``rounds``   ``DaggerPlan``, ``rollout_stage``, ``train_stage``: the resumable rounds under one folder
===========  ==========================================================================================

See ``docs/training.md`` ("DAgger").
"""
