# No training metrics: an empty `training_metric` group entry. model=flow_drive_model has no trajectory in training
# mode unless model.sample_in_training=true, which the devkit's displacement metrics need (they run on training
# and validation batches alike).
