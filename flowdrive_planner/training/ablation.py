"""The balancing ablation: FlowDrive⁻ (no balancing), scenario-based and cluster-based models trained with equal
budgets, each evaluated in closed loop as FlowDrive and FlowDrive*, non-reactive and reactive, and a Markdown report.

Layout under the ablation folder ``ROOT``::

    ROOT/<strategy>/            the training run of one strategy (model.pt, losses.csv, checkpoints/)
    ROOT/eval/<name>.json       one closed-loop evaluation (``world.simulation.suite.write_results``)

Stages are separate so that they can run in parallel shells (e.g. one ``--stage train --strategies none`` per core)
and be resumed: a finished training run (``model.pt`` present) and an existing evaluation file are not redone.
Every strategy gets the same configuration apart from ``data.balance``: same steps, batch, seed and data.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, cast

from flowdrive_planner.training.balancing import BALANCE_STRATEGIES, BalanceStrategy
from flowdrive_planner.training.config import TrainingConfig
from flowdrive_planner.world.parallel import BACKENDS

__all__ = [
    "EVAL_MODES",
    "AblationPlan",
    "Evaluation",
    "evaluate",
    "evaluation_name",
    "render_report",
    "train_strategy",
]

LOGGER = logging.getLogger(__name__)
EVAL_MODES = ("flowdrive", "flowdrive_star")
BASELINE = "constant_velocity"
STRATEGY_LABELS = {"none": "FlowDrive⁻ (no balancing)", "scenario": "scenario-based", "cluster": "cluster-based"}


@dataclass(frozen=True)
class AblationPlan:
    """What to train and evaluate: ``root`` folder, the shared training ``config`` (its ``data.balance`` is
    replaced per strategy), the strategies, the planner modes, the reactivity settings, the suite subset and the
    simulation workers: ``workers`` processes of ``backend`` "pool" or "ray" (at ``ray_address``), as in
    :func:`~flowdrive_planner.world.parallel.map_tasks`."""

    root: Path
    config: TrainingConfig
    strategies: Tuple[str, ...] = BALANCE_STRATEGIES
    modes: Tuple[str, ...] = EVAL_MODES
    reactive: Tuple[bool, ...] = (False, True)
    suite: str = "synthetic-val"
    per_type: Optional[int] = None
    workers: int = 1
    planner_seed: int = 0
    backend: str = "pool"
    ray_address: Optional[str] = None

    def __post_init__(self) -> None:
        bad = [s for s in self.strategies if s not in BALANCE_STRATEGIES]
        if bad or not self.strategies:
            raise ValueError(
                f"AblationPlan.strategies: expected a non-empty subset of {BALANCE_STRATEGIES}, got "
                f"{list(self.strategies)}"
            )
        bad = [m for m in self.modes if m not in EVAL_MODES]
        if bad or not self.modes:
            raise ValueError(f"AblationPlan.modes: expected a non-empty subset of {EVAL_MODES}, got {list(self.modes)}")
        if not self.reactive:
            raise ValueError("AblationPlan.reactive: expected at least one of non-reactive / reactive")
        if self.per_type is not None and self.per_type < 1:
            raise ValueError(f"AblationPlan.per_type: expected >= 1 or None, got {self.per_type}")
        if self.workers < 1:
            raise ValueError(f"AblationPlan.workers: expected >= 1, got {self.workers}")
        if self.backend not in BACKENDS:
            raise ValueError(f"AblationPlan.backend: expected one of {list(BACKENDS)}, got {self.backend!r}")

    def run_dir(self, strategy: str) -> Path:
        """The training folder of ``strategy``."""
        return Path(self.root) / strategy

    def strategy_config(self, strategy: str) -> TrainingConfig:
        """The shared configuration with ``data.balance = strategy`` and the strategy's output folder."""
        data = replace(self.config.data, balance=cast(BalanceStrategy, strategy))
        loop = replace(self.config.loop, output_dir=str(self.run_dir(strategy)))
        return replace(self.config, data=data, loop=loop)


@dataclass(frozen=True)
class Evaluation:
    """One closed-loop evaluation: a ``planner`` name, the model ``strategy`` (None for the baseline) and the
    agents' reactivity."""

    planner: str
    strategy: Optional[str]
    reactive: bool


def evaluation_name(item: Evaluation, per_type: Optional[int] = None) -> str:
    """File stem of an evaluation, e.g. ``cluster-flowdrive_star-nr`` (whole suite) or
    ``cluster-flowdrive_star-nr-first2`` (the first 2 scenarios of each type)."""
    agents = "r" if item.reactive else "nr"
    subset = "" if per_type is None else f"-first{per_type}"
    return f"{item.strategy or 'baseline'}-{item.planner}-{agents}{subset}"


def train_strategy(plan: AblationPlan, strategy: str) -> Path:
    """Train (or resume) the model of ``strategy``; returns its ``model.pt`` (already there: nothing is redone)."""
    from flowdrive_planner.training.launch import run_training

    model = plan.run_dir(strategy) / "model.pt"
    if model.is_file():
        LOGGER.info("ablation: %s already trained (%s)", strategy, model)
        return model
    config = plan.strategy_config(strategy)
    plan.run_dir(strategy).mkdir(parents=True, exist_ok=True)
    (plan.run_dir(strategy) / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    tic = time.perf_counter()
    result = run_training(config)
    minutes = (time.perf_counter() - tic) / 60.0
    (plan.run_dir(strategy) / "train_time.json").write_text(json.dumps({"minutes": round(minutes, 2)}) + "\n")
    if result.model_path is None:
        raise RuntimeError(f"ablation: training {strategy} stopped at step {result.step} without a model file")
    return Path(result.model_path)


def evaluations(plan: AblationPlan) -> List[Evaluation]:
    """The baseline per reactivity, then every strategy x mode x reactivity."""
    items = [Evaluation(BASELINE, None, r) for r in plan.reactive]
    items += [Evaluation(m, s, r) for s in plan.strategies for m in plan.modes for r in plan.reactive]
    return items


def evaluate(plan: AblationPlan, item: Evaluation, progress: bool = True) -> Path:
    """Run one evaluation on the suite (skipped when its JSON exists); returns the JSON path."""
    from flowdrive_planner.world.simulation.suite import cases_map_style, load_suite, run_suite, write_results

    path = Path(plan.root) / "eval" / f"{evaluation_name(item, plan.per_type)}.json"
    if path.is_file():
        LOGGER.info("ablation: %s exists, skipped", path)
        return path
    options: Dict[str, str] = {"seed": str(plan.planner_seed)}
    if item.strategy is not None:
        model = plan.run_dir(item.strategy) / "model.pt"
        if not model.is_file():
            raise FileNotFoundError(f"ablation: {model} not found; run --stage train for {item.strategy} first")
        options["checkpoint"] = str(model)
    cases, _ = load_suite(plan.suite, plan.per_type)
    tic = time.perf_counter()
    scores = run_suite(
        cases,
        item.planner,
        item.reactive,
        plan.workers,
        progress,
        options,
        backend=plan.backend,
        ray_address=plan.ray_address,
    )
    seconds = round(time.perf_counter() - tic, 1)
    meta: Dict[str, object] = {
        "planner": item.planner,
        "strategy": item.strategy,
        "reactive": item.reactive,
        "suite": plan.suite,
        "map_style": cases_map_style(cases),
        "per_type": plan.per_type,
        "scenarios": len(cases),
        "seconds": seconds,
    }
    write_results(path, scores, meta)
    return path


def _read_evaluations(root: Path) -> Dict[str, Mapping[str, Any]]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((Path(root) / "eval").glob("*.json"))}


def _cell(results: Mapping[str, Mapping[str, Any]], name: str, row: str) -> str:
    entry = results.get(name)
    if entry is None or row not in entry["types"]:
        return "–"
    return f"{entry['types'][row]['score']:.3f}"


def render_report(plan: AblationPlan, commands: Sequence[str], title: str = "Balancing ablation") -> str:
    """Markdown: the mean scores of every evaluation found under ``plan.root/eval``, then one per-type table per
    (mode, reactivity) with the baseline beside each strategy, then the reproduction ``commands``."""
    wanted = {evaluation_name(item, plan.per_type) for item in evaluations(plan)}
    results = {name: entry for name, entry in _read_evaluations(plan.root).items() if name in wanted}
    if not results:
        raise FileNotFoundError(f"ablation report: no evaluations of this plan under {Path(plan.root) / 'eval'}")
    lines = [f"## {title}", ""]
    first = next(iter(results.values()))["meta"]
    subset = "" if first.get("per_type") is None else f" (the first {first['per_type']} of each type)"
    lines.append(
        f"Suite `{first['suite']}`, {first['scenarios']} scenarios per evaluation{subset}; mean nuPlan "
        "closed-loop score."
    )
    for strategy in plan.strategies:
        info, used = plan.run_dir(strategy) / "train_time.json", plan.run_dir(strategy) / "config.json"
        if info.is_file() and used.is_file():  # the run's own settings, not this command's
            minutes, loop = json.loads(info.read_text())["minutes"], json.loads(used.read_text())["loop"]
            lines.append(
                f"- {STRATEGY_LABELS[strategy]}: trained in {minutes:.1f} min wall time "
                f"({loop['max_steps']} steps of {loop['batch_size']} samples)."
            )
    lines += ["", "| model | " + " | ".join(_column(m, r) for m in plan.modes for r in plan.reactive) + " |"]
    lines.append("|---" * (1 + len(plan.modes) * len(plan.reactive)) + "|")
    base = [_cell(results, evaluation_name(Evaluation(BASELINE, None, r), plan.per_type), "all") for r in plan.reactive]
    lines.append("| constant velocity | " + " | ".join(base * len(plan.modes)) + " |")
    for strategy in plan.strategies:
        cells = [
            _cell(results, evaluation_name(Evaluation(m, strategy, r), plan.per_type), "all")
            for m in plan.modes
            for r in plan.reactive
        ]
        lines.append(f"| {STRATEGY_LABELS[strategy]} | " + " | ".join(cells) + " |")
    for mode in plan.modes:
        for reactive in plan.reactive:
            lines += ["", f"### {_column(mode, reactive)}, per scenario type", ""]
            names = [evaluation_name(Evaluation(BASELINE, None, reactive), plan.per_type)]
            names += [evaluation_name(Evaluation(mode, s, reactive), plan.per_type) for s in plan.strategies]
            heads = ["constant velocity"] + [STRATEGY_LABELS[s] for s in plan.strategies]
            lines += ["| type | " + " | ".join(heads) + " |", "|---" * (1 + len(heads)) + "|"]
            rows = sorted({t for n in names if n in results for t in results[n]["types"] if t != "all"})
            for row in [*rows, "all"]:
                lines.append(f"| {row} | " + " | ".join(_cell(results, n, row) for n in names) + " |")
    lines += ["", "Reproduce:", "", "```bash", *commands, "```", ""]
    return "\n".join(lines)


def _column(mode: str, reactive: bool) -> str:
    label = "FlowDrive*" if mode == "flowdrive_star" else "FlowDrive"
    return f"{label} {'R' if reactive else 'NR'}"
