"""Fixtures of the training tests: a small dataset exported by the embedded world (2 scenarios, 24 samples)."""

from __future__ import annotations

from pathlib import Path

import pytest

from flowdrive_planner.world.synthetic.export import ExportConfig, export_dataset


@pytest.fixture(scope="session")
def exported_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder with ``index.json`` and two shards of 12 samples (one scenario each)."""
    folder = tmp_path_factory.mktemp("export")
    export_dataset(folder, ExportConfig(num_scenarios=2, scenarios_per_shard=1), progress=False)
    return folder
