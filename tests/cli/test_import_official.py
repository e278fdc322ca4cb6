"""``flowdrive import-official IN.pth OUT.pt``."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from flowdrive_planner.cli import build_parser, main
from flowdrive_planner.model import export_official_checkpoint, load_checkpoint, read_checkpoint
from tests.model.scenes import make_net


def test_import_official_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    net = make_net(6)
    source = export_official_checkpoint(tmp_path / "official.pth", net)
    target = tmp_path / "out" / "flowdrive.pt"
    assert main(["import-official", str(source), str(target)]) == 0
    assert "5,533,316 parameters" in capsys.readouterr().out
    contents = read_checkpoint(target)
    assert contents.extra == {"imported_from": str(source)}
    assert not contents.net.config.first_token_always_valid
    for name, value in net.state_dict().items():
        assert torch.equal(contents.net.state_dict()[name], value), name
    assert main(["import-official", "--first-token-always-valid", str(source), str(target)]) == 0
    assert load_checkpoint(target).config.first_token_always_valid


def test_import_official_errors_exit_nonzero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pth"
    bad.write_text("nope")
    assert main(["import-official", str(bad), str(tmp_path / "out.pt")]) == 1
    assert "flowdrive import-official: error: checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "out.pt").exists()
    assert main([]) == 2  # no subcommand: help on stderr


def test_parser_lists_subcommands() -> None:
    assert "import-official" in build_parser().format_help()


def test_import_official_refuses_to_write_onto_its_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = export_official_checkpoint(tmp_path / "official.pth", make_net(6))
    before = source.read_bytes()
    (tmp_path / "link.pt").symlink_to(source)
    for target in (source, tmp_path / "." / "official.pth", tmp_path / "link.pt"):
        assert main(["import-official", str(source), str(target)]) == 1
        assert "is the input file" in capsys.readouterr().err
    assert source.read_bytes() == before
