"""Check a submission image (or any devkit environment) the way its server will use it.

1. Ask ``entrypoint.sh`` for the server command it would run (its ``FLOWDRIVE_PRINT_COMMAND=1`` mode) and check that
   the devkit's ``run_submission_planner.py`` is where the command says.
2. Import the server's modules (the gRPC server, the generated protocol, the servicer and the script itself).
3. Compose the devkit's ``default_submission_planner`` config with the command's Hydra overrides and build the
   planner with the devkit's ``build_planners(cfg.planner, None)``, as the servicer does on ``InitializePlanner``.
4. Initialize the planner with an empty route and no map, which loads its network (the configured checkpoint).

Run at image build time (``docker/Dockerfile``) and by ``tests/nuplan/simulation/test_submission.py``::

    python docker/check_image.py [--entrypoint docker/entrypoint.sh] [--no-load] [hydra overrides ...]
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import subprocess
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

__all__ = [
    "SERVER_MODULES",
    "SERVER_SCRIPT",
    "build_submission_planner",
    "compose_submission_config",
    "entrypoint_command",
    "hydra_version_base",
    "load_planner_network",
    "main",
    "server_overrides",
]

LOG = logging.getLogger("check_image")

SERVER_SCRIPT = "run_submission_planner.py"
# what the devkit's submission server imports (the script last: importing it sets NUPLAN_* defaults)
SERVER_MODULES = (
    "grpc",
    "nuplan.submission.challenge_pb2_grpc",
    "nuplan.submission.challenge_servicers",
    "nuplan.submission.submission_planner",
    "nuplan.planning.script.run_submission_planner",
)


def entrypoint_command(
    entrypoint: Path, env: Optional[Mapping[str, str]] = None, args: Sequence[str] = ()
) -> List[str]:
    """The command ``entrypoint`` would ``exec``, one argument per element (``env``: its environment, default
    this process's; ``args``: extra arguments for the entrypoint).

    Raises:
        RuntimeError: the entrypoint refused its settings (the message has its error).
    """
    environment = dict(os.environ if env is None else env)
    environment["FLOWDRIVE_PRINT_COMMAND"] = "1"
    result = subprocess.run(
        ["bash", str(entrypoint), *args], env=environment, capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        raise RuntimeError(f"{entrypoint} exited with status {result.returncode}: {result.stderr.strip()}")
    return result.stdout.splitlines()


def server_overrides(command: Sequence[str]) -> List[str]:
    """The Hydra overrides of a server command: the arguments after ``run_submission_planner.py``.

    Raises:
        ValueError: no argument names ``run_submission_planner.py``.
    """
    for index, argument in enumerate(command):
        if Path(argument).name == SERVER_SCRIPT:
            return list(command[index + 1 :])
    raise ValueError(f"server command: expected an argument naming {SERVER_SCRIPT}, got {list(command)}")


def hydra_version_base() -> Dict[str, Any]:
    """``initialize_config_dir`` keywords for the devkit's scripts' behaviour: their ``@hydra.main`` gives no
    ``version_base``, which Hydra >= 1.2 reads as 1.1 (Hydra 1.1 has no such parameter)."""
    import hydra

    major, minor = (int(part) for part in hydra.__version__.split(".")[:2])
    return {"version_base": "1.1"} if (major, minor) >= (1, 2) else {}


def compose_submission_config(overrides: Sequence[str]) -> Any:
    """The devkit's ``default_submission_planner`` config with ``overrides`` (what ``run_submission_planner``'s
    ``main`` receives; its ``planner`` node is what the server's servicer builds from)."""
    import nuplan.planning.script as devkit_script
    from hydra import compose, initialize_config_dir

    config_dir = Path(devkit_script.__file__).resolve().parent / "config" / "simulation"
    with initialize_config_dir(config_dir=str(config_dir), **hydra_version_base()):
        return compose("default_submission_planner", overrides=list(overrides))


def build_submission_planner(planner_config: Any) -> Any:
    """The planner the servicer builds on ``InitializePlanner``: ``build_planners(planner_config, None)``, which must
    give exactly one planner.

    Raises:
        ValueError: the config gives no planner or several.
    """
    from nuplan.planning.script.builders.planner_builder import build_planners

    planners = build_planners(planner_config, None)
    if len(planners) != 1:
        raise ValueError(f"submission planner config: expected exactly 1 planner, got {len(planners)}")
    return planners[0]


def load_planner_network(planner: Any) -> None:
    """Initialize ``planner`` with an empty route and no map: FlowDrivePlanner loads its network there (a planning
    step needs the map, initialization does not)."""
    from nuplan.common.actor_state.state_representation import StateSE2
    from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization

    planner.initialize(
        PlannerInitialization(route_roadblock_ids=[], mission_goal=StateSE2(0.0, 0.0, 0.0), map_api=None)
    )


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the checks; 0 when they pass (a failure raises with its reason)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--entrypoint", type=Path, default=Path(__file__).resolve().with_name("entrypoint.sh"))
    parser.add_argument("--no-load", action="store_true", help="build the planner but do not load its network")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides, passed to the entrypoint")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")

    command = entrypoint_command(args.entrypoint, args=args.overrides)
    overrides = server_overrides(command)
    script = Path(command[len(command) - len(overrides) - 1])
    if not script.is_file():
        raise FileNotFoundError(f"the entrypoint runs {script}, which does not exist (NUPLAN_DEVKIT_ROOT?)")
    for module in SERVER_MODULES:
        importlib.import_module(module)
    cfg = compose_submission_config(overrides)
    planner = build_submission_planner(cfg.planner)
    LOG.info("built %s (%s) from %s", planner.name(), type(planner).__name__, " ".join(overrides))
    if not args.no_load:
        load_planner_network(planner)
        LOG.info("network loaded")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
