"""Training: augmentation, data balancing, datasets, the sampler, the schedule and the (DDP) trainer.

Import from the submodules (this package file imports nothing, so ``flowdrive --help`` stays fast):

=================  ======================================================================================
``augmentation``   ego-state perturbation, quintic refit of the first 2 s, re-centring (``augment``)
``recenter``       batched SE2 change of ego frame for features and futures
``quintic``        quintic polynomials from boundary conditions
``balancing``      descriptors, k-means ``ClusterModel`` (npz/json), inverse-frequency ``sample_weights``
``sampler``        ``BalancedSampler`` (weighted / shuffled, DDP slices, ``set_epoch``, resume)
``dataset``        ``ShardedDataset``, ``OfficialNpzDataset``, ``open_dataset``, ``collate_samples``
``npz``            memory-mapped ``.npz`` members, their CRC-32 check
``schedule``       ``WarmupCosineSchedule`` (warm-up in optimizer steps)
``config``         ``TrainingConfig`` and ``load_training_config`` (YAML + overrides)
``trainer``        ``Trainer`` (AdamW, clipping, EMA, DDP, checkpoints, resume, CSV)
``rank_streams``   ``RankStreams``: a rank's flow / augmentation generator and dropout stream
``checkpoints``    checkpoint file names, newest, keep the last k
``loss_log``       the loss CSV
``non_finite``     ``NonFiniteTrainingError``: the stop on a non-finite loss or gradient, naming the samples
``distributed``    process-group helpers
``commands``       ``flowdrive train`` / ``flowdrive cluster``
``cluster_plots``  the cluster figures
``dagger``         DAgger: closed-loop rollouts relabelled by the expert, fine-tuning rounds (a package)
=================  ======================================================================================

See ``docs/training.md``.
"""
