"""docker/: the image exposes the devkit's submission port, installs every package source of pyproject.toml from a
build context that contains them, and runs docker/entrypoint.sh, whose server command selects planner=flow_drive_star
from our config package and turns the container's settings into Hydra overrides (or refuses them)."""

from __future__ import annotations

import fnmatch
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Dict, List, Optional

import pytest
from omegaconf import OmegaConf

from tests.config_catalog import CONFIG_DIR, package_dirs

REPO_ROOT = Path(__file__).resolve().parents[1]
DOCKER_DIR = REPO_ROOT / "docker"
ENTRYPOINT = DOCKER_DIR / "entrypoint.sh"
DEVKIT_SEARCHPATH = ["pkg://nuplan.planning.script.config.common", "pkg://nuplan.planning.script.experiments"]


def _instructions() -> List[List[str]]:
    """The Dockerfile's instructions as [KEYWORD, rest] (continuation lines joined, comments dropped)."""
    lines = [
        line for line in DOCKER_DIR.joinpath("Dockerfile").read_text().splitlines() if not line.lstrip().startswith("#")
    ]
    joined = re.sub(r"\\\n", " ", "\n".join(lines))
    return [line.strip().split(None, 1) for line in joined.splitlines() if line.strip()]


def _values(keyword: str) -> List[str]:
    """The arguments of every ``keyword`` instruction, in order."""
    return [parts[1] for parts in _instructions() if len(parts) == 2 and parts[0].upper() == keyword]


def _env() -> Dict[str, str]:
    pairs = [re.findall(r"(\w+)=(\S*)", rest) for rest in _values("ENV")]
    return {name: value for found in pairs for name, value in found}


def _copies() -> List[List[str]]:
    """Each COPY as its sources plus the destination (last)."""
    return [[part for part in rest.split() if not part.startswith("--")] for rest in _values("COPY")]


def _entrypoint(env: Optional[Dict[str, str]] = None, *args: str) -> subprocess.CompletedProcess:
    if shutil.which("bash") is None:
        pytest.skip("bash is not available")
    environment = {key: value for key, value in os.environ.items() if not key.startswith("FLOWDRIVE_")}
    environment.update(env or {}, FLOWDRIVE_PRINT_COMMAND="1")
    return subprocess.run(["bash", str(ENTRYPOINT), *args], env=environment, capture_output=True, text=True)


def _overrides(env: Optional[Dict[str, str]] = None, *args: str) -> List[str]:
    result = _entrypoint(env, *args)
    assert result.returncode == 0, result.stderr
    command = result.stdout.splitlines()
    script = next(i for i, arg in enumerate(command) if arg.endswith("/run_submission_planner.py"))
    return command[script + 1 :]


def _match(pattern: List[str], parts: List[str]) -> bool:
    """Docker's ignore-file matching of one pattern (per path element; ``**`` spans any number of elements)."""
    if not pattern:
        return not parts
    if pattern[0] == "**":
        return any(_match(pattern[1:], parts[i:]) for i in range(len(parts) + 1))
    return bool(parts) and fnmatch.fnmatchcase(parts[0], pattern[0]) and _match(pattern[1:], parts[1:])


def _ignored(path: str, patterns: List[str]) -> bool:
    """Docker's rule: the last pattern that matches the path or a folder above it decides; ``!`` re-includes."""
    parts, ignored = path.split("/"), False
    for raw in patterns:
        pattern = raw[1:] if raw.startswith("!") else raw
        if any(_match(pattern.strip("/").split("/"), parts[:n]) for n in range(1, len(parts) + 1)):
            ignored = not raw.startswith("!")
    return ignored


def test_the_ignore_matcher_follows_dockers_rules() -> None:
    patterns = ["*", "!src/", "!docker/run.sh", "**/__pycache__"]
    assert [_ignored(p, patterns) for p in ("src/a/b.py", "docker/run.sh", "src/__pycache__/b.pyc", ".venv/x")] == [
        False,
        False,
        True,
        True,
    ]


def test_the_image_exposes_and_configures_the_devkit_submission_port() -> None:
    assert _values("EXPOSE") == ["50051"]
    assert _env()["SUBMISSION_CONTAINER_PORT"] == "50051"


def test_the_image_runs_the_copied_entrypoint_and_checks_itself_with_it() -> None:
    entrypoint = re.findall(r'"([^"]+)"', _values("ENTRYPOINT")[0])
    assert entrypoint == ["/flowdrive/entrypoint.sh"]
    destinations = {f"{copy[-1].rstrip('/')}/{Path(source).name}": source for copy in _copies() for source in copy[:-1]}
    assert destinations.get(entrypoint[0]) == "docker/entrypoint.sh"
    assert destinations.get("/flowdrive/check_image.py") == "docker/check_image.py"
    assert any(
        "python /flowdrive/check_image.py --entrypoint /flowdrive/entrypoint.sh" in run for run in _values("RUN")
    )


def test_the_image_installs_the_devkit_at_a_pinned_commit_where_the_entrypoint_looks() -> None:
    arguments = dict(re.findall(r"(\w+)=(\S+)", " ".join(_values("ARG"))))
    assert re.fullmatch(r"[0-9a-f]{40}", arguments["NUPLAN_DEVKIT_REF"])
    assert _env()["NUPLAN_DEVKIT_ROOT"] == "/nuplan_devkit"
    assert 'DEVKIT_ROOT="${NUPLAN_DEVKIT_ROOT:-/nuplan_devkit}"' in ENTRYPOINT.read_text()


def test_the_image_copies_every_package_source_from_a_context_that_holds_it() -> None:
    sources = {source for copy in _copies() for source in copy[:-1]}
    required = {"pyproject.toml", "README.md", *package_dirs().values()}
    assert required <= sources, f"not copied into the image: {sorted(required - sources)}"
    assert any(re.search(r"pip install -c \S+ /tmp/flowdrive-src", run) for run in _values("RUN"))
    patterns = [
        line.strip()
        for line in (DOCKER_DIR / "Dockerfile.dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    files = []
    for source in sorted(sources):
        root = REPO_ROOT / source
        walked = [root] if root.is_file() else [p for p in root.rglob("*") if p.is_file()]
        files += [p.relative_to(REPO_ROOT).as_posix() for p in walked if "__pycache__" not in p.parts]
    assert [f for f in files if _ignored(f, patterns)] == []
    assert all(_ignored(path, patterns) for path in (".venv/bin/python", ".git/HEAD", "tests/test_configs.py"))


def test_the_entrypoint_serves_flow_drive_star_from_our_config_package() -> None:
    overrides = _overrides()
    assert "planner=flow_drive_star" in overrides
    assert "planner.flow_drive_star.device='auto'" in overrides
    assert not [o for o in overrides if ".checkpoint_path=" in o]  # the planner config's default checkpoint
    searchpath = [o for o in overrides if o.startswith("hydra.searchpath=")]
    assert len(searchpath) == 1
    entries = [entry.strip() for entry in searchpath[0].split("=", 1)[1].strip("[]").split(",")]
    assert entries == ["pkg://flowdrive_planner.config", *DEVKIT_SEARCHPATH]
    assert "flowdrive_planner.config" in package_dirs()
    planner = OmegaConf.load(CONFIG_DIR / "planner" / "flow_drive_star.yaml")
    assert "_target_" in planner.flow_drive_star


def test_the_entrypoint_turns_the_settings_into_overrides() -> None:
    env = {
        "FLOWDRIVE_NUM_THREADS": "4",
        "FLOWDRIVE_CHECKPOINT": "/models/flow drive.pt",
        "FLOWDRIVE_CHECKPOINT_FORMAT": "official",
        "FLOWDRIVE_DEVICE": "cuda:0",
        "FLOWDRIVE_OUTPUT_DIR": "/out",
    }
    overrides = _overrides(env, "planner.flow_drive_star.seed=3")
    node = "planner.flow_drive_star"
    expected = [
        f"{node}.num_threads=4",
        f"{node}.checkpoint_path='/models/flow drive.pt'",
        f"{node}.checkpoint_format=official",
        f"{node}.device='cuda:0'",
        "output_dir='/out'",
    ]
    assert [o for o in expected if o not in overrides] == []
    assert overrides[-1] == f"{node}.seed=3"  # arguments come last: they override the settings


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("FLOWDRIVE_NUM_THREADS", "0"),
        ("FLOWDRIVE_NUM_THREADS", "two"),
        ("FLOWDRIVE_CHECKPOINT", "/m/it's.pt"),
        ("FLOWDRIVE_CHECKPOINT_FORMAT", "onnx;rm"),
        ("FLOWDRIVE_DEVICE", "cuda'"),
    ],
)
def test_the_entrypoint_refuses_bad_settings_naming_them(name: str, value: str) -> None:
    result = _entrypoint({name: value})
    assert result.returncode == 2 and result.stdout == ""
    assert name in result.stderr and value in result.stderr
