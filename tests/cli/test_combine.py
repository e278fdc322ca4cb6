"""``flowdrive combine``: two generated exports read as one training set; the refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from flowdrive_planner.cli import main
from flowdrive_planner.training.dataset import open_dataset


@pytest.fixture(scope="module")
def two_exports(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``root/a`` (seed 0) and ``root/b`` (seed 1): one scenario each, planning instants 5 s apart."""
    root = tmp_path_factory.mktemp("exports")
    for name, seed in (("a", "0"), ("b", "1")):
        command = ["generate", "--output", str(root / name), "--num-scenarios", "1", "--first-seed", seed]
        assert main([*command, "--stride", "5", "--no-progress"]) == 0
    return root


def test_the_combined_index_reads_both_sources_in_order(two_exports: Path, capsys: pytest.CaptureFixture) -> None:
    output = two_exports / "mix"
    assert (
        main(["combine", str(two_exports / "a"), str(two_exports / "b" / "index.json"), "--output", str(output)]) == 0
    )
    assert "6 samples of 2 scenarios in 2 shards from 2 sources" in capsys.readouterr().out
    mixed, first, second = (open_dataset(two_exports / name) for name in ("mix", "a", "b"))
    assert len(first) == len(second) == 3 and len(mixed) == 6
    for row, (source, source_row) in enumerate(
        [(first, 0), (first, 1), (first, 2), (second, 0), (second, 1), (second, 2)]
    ):
        assert torch.equal(mixed[row].future, source[source_row].future)
        assert torch.equal(mixed[row].features.ego_current_state, source[source_row].features.ego_current_state)
    assert not torch.equal(mixed[0].future, mixed[3].future)  # two different scenarios
    assert not list(output.glob("*.npz"))  # nothing copied


def test_combine_refuses_an_existing_index_a_source_and_an_export_folder(
    two_exports: Path, capsys: pytest.CaptureFixture
) -> None:
    output = two_exports / "again"
    sources = [str(two_exports / "a"), str(two_exports / "b")]
    assert main(["combine", *sources, "--output", str(output)]) == 0
    before = (output / "index.json").read_text()
    assert main(["combine", sources[0], "--output", str(output)]) == 1
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert (output / "index.json").read_text() == before  # nothing lost
    assert main(["combine", sources[0], "--output", str(output), "--overwrite"]) == 0
    assert json.loads((output / "index.json").read_text())["num_scenarios"] == 1
    assert main(["combine", *sources, "--output", sources[0], "--overwrite"]) == 1
    assert "is one of the sources" in capsys.readouterr().err
    assert main(["combine", sources[1], "--output", str(two_exports / "a"), "--overwrite"]) == 1
    assert "holds shards of its own" in capsys.readouterr().err
    assert main(["combine", str(two_exports / "missing"), "--output", str(two_exports / "m")]) == 1
    assert "missing" in capsys.readouterr().err
