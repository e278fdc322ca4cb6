"""The generate / simulate / render subcommands, through their own parsers."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pytest

from flowdrive_planner.cli import generate, render, simulate


def _parse(argv: list) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="flowdrive")
    subparsers = parser.add_subparsers(dest="command")
    for register in (generate.register, simulate.register, render.register):
        register(subparsers)
    return parser.parse_args(argv)


def test_generate_simulate_render(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    args = _parse(
        ["generate", "--output", str(tmp_path / "data"), "--num-scenarios", "1", "--stride", "5", "--no-progress"]
    )
    assert args.func(args) == 0
    assert json.loads((tmp_path / "data" / "index.json").read_text())["num_samples"] == 3
    args = _parse(
        [
            "simulate",
            "--planner",
            "constant_velocity",
            "--types",
            "stopping_with_lead",
            "--per-type",
            "1",
            "--output",
            str(tmp_path / "scores.json"),
            "--no-progress",
            "--failures",
        ]
    )
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "stopping_with_lead" in out
    assert "| type | n | < 1 | rear |" in out and "| stopping_with_lead | 1 | 1 | 1 |" in out
    assert "| type | n | step ms median | step ms p95 | planner CPU s / simulated s |" in out
    assert "| stopping_with_lead | 1 |" in out.split("Planner step time per type")[1]
    results = json.loads((tmp_path / "scores.json").read_text())
    assert results["meta"]["planner"] == "constant_velocity"
    assert results["scenarios"][0]["planner_timing"]["steps"] == 150
    args = _parse(
        ["render", "--seed", "2", "--time", "1.0", "--planner", "expert", "--output", str(tmp_path / "x.png")]
    )
    assert args.func(args) == 0 and (tmp_path / "x.png").stat().st_size > 10_000


def test_backend_options_default_to_the_pool_and_ray_without_ray_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for command in (["simulate"], ["generate", "--output", str(tmp_path)]):
        args = _parse(command)
        assert (args.workers, args.backend, args.ray_address) == (1, "pool", None)
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails, installed or not
    for command in (["simulate"], ["generate", "--output", str(tmp_path)]):
        args = _parse([*command, "--backend", "ray", "--workers", "2"])
        with pytest.raises(SystemExit, match=r'flowdrive .*: .*pip install "flowdrive-planner\[ray\]"'):
            args.func(args)
        args = _parse([*command, "--ray-address", "auto"])
        with pytest.raises(SystemExit, match="--ray-address needs --backend ray"):
            args.func(args)
        args = _parse([*command, "--workers", "0"])
        with pytest.raises(SystemExit, match="--workers expected an integer >= 1"):
            args.func(args)
    assert not list(tmp_path.iterdir())  # refused before writing anything


def test_generate_refuses_suite_seeds(tmp_path: Path) -> None:
    args = _parse(["generate", "--output", str(tmp_path), "--first-seed", "999999999", "--num-scenarios", "5"])
    with pytest.raises(ValueError, match="training seeds"):
        args.func(args)


def test_generate_refuses_a_dataset_folder_unless_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    command = ["generate", "--output", str(tmp_path), "--num-scenarios", "1", "--stride", "5", "--no-progress"]
    (tmp_path / "shard_00003.npz").write_bytes(b"stale shard of an older, larger export")
    args = _parse(command)
    with pytest.raises(FileExistsError, match=r"is not empty \(shard_00003.npz\).*--overwrite"):
        args.func(args)
    args = _parse([*command, "--overwrite"])
    assert args.func(args) == 0 and "wrote 3 samples" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json", "shard_00000.npz"]


@pytest.mark.parametrize("value", ["0", "-1"])
def test_count_options_below_one_are_refused(tmp_path: Path, value: str) -> None:
    for command, option in (
        (["simulate"], "--per-type"),
        (["simulate"], "--threads"),
        (["generate", "--output", str(tmp_path)], "--num-scenarios"),
        (["generate", "--output", str(tmp_path)], "--scenarios-per-shard"),
    ):
        args = _parse([*command, option, value])
        with pytest.raises(SystemExit, match=f"flowdrive {command[0]}: {option} expected an integer >= 1, got {value}"):
            args.func(args)
    assert not list(tmp_path.iterdir())


def test_generate_refuses_the_held_out_map_style_unless_allowed(tmp_path: Path) -> None:
    command = ["generate", "--output", str(tmp_path), "--num-scenarios", "1", "--stride", "11", "--no-progress"]
    args = _parse([*command, "--map-styles", "standard,tight"])
    with pytest.raises(ValueError, match=r"--map-styles: .*\['tight'\] is the held-out .*--allow-held-out"):
        args.func(args)
    args = _parse([*command, "--map-styles", "wide,curvy"])
    with pytest.raises(ValueError, match=r"--map-styles: map_style: expected one of \['standard', 'wide', 'tight'\]"):
        args.func(args)
    assert not list(tmp_path.iterdir())  # refused before writing anything
    args = _parse([*command, "--map-styles", "tight", "--allow-held-out"])
    assert args.func(args) == 0
    assert json.loads((tmp_path / "index.json").read_text())["map_styles"] == ["tight"]
    assert _parse(command).map_styles == "standard"


def test_render_draws_a_scenario_of_a_map_style(tmp_path: Path) -> None:
    args = _parse(["render", "--seed", "1", "--type", "changing_lane", "--map-style", "tight"])
    args.output = tmp_path / "tight.png"
    assert args.func(args) == 0 and args.output.stat().st_size > 10_000
    args = _parse(["render", "--record", str(tmp_path), "--map-style", "tight"])
    with pytest.raises(ValueError, match="--map-style: a recorded run has its map style"):
        args.func(args)
