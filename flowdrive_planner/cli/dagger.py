"""``flowdrive dagger``: closed-loop training with the expert (:mod:`flowdrive_planner.training.dagger`,
``docs/training.md``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, List

__all__ = ["register"]

STAGES = ("rollout", "train", "all")


def _dagger(args: argparse.Namespace) -> int:
    from flowdrive_planner.training.config import load_training_config
    from flowdrive_planner.training.dagger.rollout import RolloutConfig
    from flowdrive_planner.training.dagger.rounds import DaggerPlan, rollout_stage, train_stage
    from flowdrive_planner.world.simulation.closed_loop import SimulationConfig

    overrides: List[str] = list(args.overrides)
    plan = DaggerPlan(
        root=Path(args.root),
        data=Path(args.data),
        training=load_training_config(args.config, overrides),
        rollout=RolloutConfig(
            mode=args.mode,
            planner_seed=args.planner_seed,
            record_stride_s=args.stride,
            simulation=SimulationConfig(reactive=args.reactive),
            scenarios_per_shard=args.scenarios_per_shard,
        ),
        base_model=None if args.base_model is None else Path(args.base_model),
        rounds=args.rounds,
        scenarios_per_round=args.scenarios_per_round,
        first_seed=args.first_seed,
        steps_per_round=args.steps_per_round,
        workers=args.workers,
    )
    for round_index in range(plan.rounds):
        if args.stage in ("rollout", "all"):
            missing = plan.missing_input(round_index, "rollout")
            if missing is not None:
                print(f"round {round_index}: the rollout waits for {missing} (--stage train)")
                return 0
            index = rollout_stage(plan, round_index, progress=not args.no_progress)
            print(f"round {round_index} data: {index}")
            _print_learner_score(round_index, index, plan.rollout.mode)
        if args.stage in ("train", "all"):
            missing = plan.missing_input(round_index, "train")
            if missing is not None:
                print(f"round {round_index}: training waits for {missing} (--stage rollout)")
                return 0
            print(f"round {round_index} model: {train_stage(plan, round_index)}")
    last = plan.model_path(plan.rounds - 1)
    if last.is_file():
        print(f"evaluate: flowdrive simulate --planner {plan.rollout.mode} --checkpoint {last}")
    return 0


def _print_learner_score(round_index: int, index: Path, mode: str) -> None:
    """The learner's closed-loop score on the round's rollouts, from the round's index (if it holds one)."""
    from flowdrive_planner.world.synthetic.export import read_index

    dagger = read_index(index).get("dagger")
    score = dagger.get("learner_score") if isinstance(dagger, dict) else None
    if isinstance(score, dict):
        print(
            f"round {round_index}: the learner ({mode}) scored {score['mean']:.3f} on its {score['scenarios']} "
            "rollout scenarios (nuPlan closed-loop score)"
        )


def register(subparsers: Any) -> None:
    """Add ``flowdrive dagger``."""
    parser = subparsers.add_parser(
        "dagger",
        help="DAgger: roll out the model in closed loop, relabel the visited states with the expert, fine-tune, repeat",
        description="Round r: stage rollout drives the model of round r-1 (round 0: --base-model) on N new training "
        "scenarios (seeds FIRST_SEED + r*N ...) with the expert in its shadow and writes the expert's plans from "
        "the visited states to ROOT/round_r/data; stage train fine-tunes that model on --data plus the data of "
        "rounds 0..r (balanced as the training config says, cluster-based by default) into ROOT/round_r/model.pt. "
        "Finished stages are kept, interrupted ones resume. Training overrides as in `flowdrive train`.",
    )
    parser.add_argument("--root", required=True, help="DAgger folder (rounds, data, models)")
    parser.add_argument("--data", required=True, help="base training data (a `flowdrive generate` folder)")
    parser.add_argument("--stage", choices=STAGES, default="all", help="what to do (default all)")
    parser.add_argument("--rounds", type=int, default=3, help="DAgger rounds (default 3)")
    parser.add_argument("--scenarios-per-round", type=int, default=100, help="new scenarios per round (default 100)")
    parser.add_argument("--steps-per-round", type=int, default=1000, help="fine-tuning steps per round (default 1000)")
    parser.add_argument(
        "--first-seed", type=int, default=100_000_000, help="seed of round 0's first scenario (default 1e8)"
    )
    parser.add_argument("--base-model", default=None, help="model of round 0 (default: the shipped network)")
    parser.add_argument(
        "--mode", choices=["flowdrive", "flowdrive_star"], default="flowdrive_star", help="the learner (default *)"
    )
    parser.add_argument("--stride", type=float, default=1.0, help="spacing of the relabelled states [s] (default 1)")
    parser.add_argument("--reactive", action="store_true", help="IDM agents in the rollouts (default log replay)")
    parser.add_argument("--planner-seed", type=int, default=0, help="sampling-noise seed of the learner")
    parser.add_argument("--scenarios-per-shard", type=int, default=4, help="scenarios per data shard (default 4)")
    parser.add_argument("--workers", type=int, default=1, help="rollout worker processes (default 1)")
    parser.add_argument("--config", type=Path, default=None, help="training YAML of the fine-tuning")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="training configuration overrides")
    parser.set_defaults(func=_dagger)
