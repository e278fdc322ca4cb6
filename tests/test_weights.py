"""The network shipped in the package: small, safe to load, and a working planner out of the box."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import flowdrive_planner.weights as weights
from flowdrive_planner.model.checkpoint import load_checkpoint
from flowdrive_planner.world.simulation.suite import load_suite, run_case

MAX_BYTES = 12 * 1024 * 1024


def test_the_embedded_model_is_small_and_loads_with_weights_only() -> None:
    path = weights.embedded_checkpoint()
    assert path.stat().st_size <= MAX_BYTES
    payload = torch.load(path, map_location="cpu", weights_only=True)  # no pickled code in the file
    assert isinstance(payload, dict)
    net = load_checkpoint(path)
    assert net.num_parameters() < 3_000_000
    assert all(torch.isfinite(p).all() for p in net.parameters())


def test_a_missing_embedded_model_names_the_file_and_the_rebuild_docs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(weights, "EMBEDDED_MODEL", "absent.pt")
    with pytest.raises(FileNotFoundError, match=r"absent\.pt.*docs/training\.md"):
        weights.embedded_checkpoint()


def test_simulate_without_a_checkpoint_uses_the_embedded_model_and_drives(tmp_path: Path) -> None:
    # FlowDrive (one sample per step, no scoring) on the first overtaking scenario: the embedded model must stay on
    # the road and make progress around the slow lead, where constant velocity drives off it.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cases, _ = load_suite("synthetic-val", 1, ["overtaking_slow_lead"])
        learned = run_case((cases[0], "flowdrive", False, {"seed": "0"}))
        baseline = run_case((cases[0], "constant_velocity", False, {}))
    finally:
        torch.set_num_threads(threads)
    assert learned.metrics["drivable_area_compliance"] == 1.0
    assert learned.score > baseline.score
