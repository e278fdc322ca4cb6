# A deterministic train / val / test split by fractions
# (flowdrive_planner.nuplan.training.splitter.FractionSplitter), for scenario builders whose logs the devkit's
# `splitter=nuplan` does not list, e.g. scenario_builder=synthetic.
# Keys are ranked by a seeded hash; a fraction > 0 always gets at least one key.
_target_: flowdrive_planner.nuplan.training.splitter.FractionSplitter
_convert_: all
val_fraction: 0.2                  # [-] share of keys for validation
test_fraction: 0.0                 # [-] share of keys for testing
key: log_name                      # log_name (no log in two splits) | token (per scenario)
seed: 0                            # [-] seed of the hash ranking
