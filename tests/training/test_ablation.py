"""The balancing ablation: per-strategy configurations, resumable stages and the Markdown report."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any, List, Optional, Sequence, Tuple

import pytest
import torch

from flowdrive_planner.cli import main
from flowdrive_planner.training.ablation import AblationPlan, Evaluation, evaluate, render_report, train_strategy
from flowdrive_planner.training.config import load_training_config
from flowdrive_planner.world.simulation import suite as suite_module
from flowdrive_planner.world.simulation.score import METRIC_NAMES, ScenarioScore
from flowdrive_planner.world.simulation.suite import SuiteCase

TINY = [
    "loop.max_steps=2",
    "loop.batch_size=4",
    "loop.progress=false",
    "data.num_workers=0",
    "data.num_clusters=3",
    "model.hidden_dim=32",
    "model.num_heads=2",
    "loop.num_threads=1",
    "loop.checkpoint_every=1",
]
# Fake closed-loop scores per (planner, strategy): the report must show exactly these means.
FAKE = {("constant_velocity", None): 0.25, ("flowdrive", "none"): 0.5, ("flowdrive", "cluster"): 0.75}


def _plan(root: Path, data: str = "", **kwargs: Any) -> AblationPlan:
    config = load_training_config("config/training/small_cpu.yaml", [f"data.path={data}", *TINY])
    return AblationPlan(root=root, config=config, **kwargs)


def test_strategies_share_everything_but_the_balance_and_the_folder(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    configs = {s: plan.strategy_config(s) for s in plan.strategies}
    assert {c.data.balance for c in configs.values()} == {"none", "scenario", "cluster"}
    assert configs["none"].loop.output_dir == str(tmp_path / "none")
    stripped = [c.to_dict() for c in configs.values()]
    for item in stripped:
        item["data"].pop("balance"), item["loop"].pop("output_dir")
    assert stripped[0] == stripped[1] == stripped[2]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("strategies", ("clusters",), "strategies"),
        ("modes", ("pdm",), "modes"),
        ("reactive", (), "reactive"),
        ("per_type", 0, "per_type"),
        ("backend", "dask", "backend"),
    ],
)
def test_bad_plans_are_rejected_naming_the_field(tmp_path: Path, field: str, value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _plan(tmp_path, **{field: value})


def test_training_writes_a_model_once_and_a_second_call_reuses_it(exported_dataset: Path, tmp_path: Path) -> None:
    plan = _plan(tmp_path, str(exported_dataset), strategies=("scenario",))
    threads = torch.get_num_threads()
    try:
        model = train_strategy(plan, "scenario")
    finally:
        torch.set_num_threads(threads)
    assert model == tmp_path / "scenario" / "model.pt" and model.is_file()
    saved = json.loads((tmp_path / "scenario" / "config.json").read_text())
    assert saved["data"]["balance"] == "scenario" and saved["loop"]["max_steps"] == 2
    stamp = model.stat().st_mtime_ns
    assert train_strategy(plan, "scenario") == model and model.stat().st_mtime_ns == stamp
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "baseline-constant_velocity-nr.json").write_text(
        json.dumps({"meta": {"suite": "synthetic-val", "scenarios": 1, "per_type": None}, "types": {}})
    )
    other = AblationPlan(root=tmp_path, config=load_training_config(), strategies=("scenario",), reactive=(False,))
    assert "(2 steps of 4 samples)" in render_report(other, [])  # the run's settings, not the report command's


def _fake_run_suite(calls: List[str], backends: List[Tuple[str, Optional[str]]]):  # type: ignore[no-untyped-def]
    def run(
        cases: Sequence[SuiteCase],
        planner: str,
        reactive: bool = False,
        workers: int = 1,
        progress: bool = True,
        options: Any = None,
        threads: Optional[int] = 1,
        backend: str = "pool",
        ray_address: Optional[str] = None,
    ) -> List[ScenarioScore]:
        checkpoint = (options or {}).get("checkpoint")
        strategy = None if checkpoint is None else Path(checkpoint).parent.name
        calls.append(f"{planner}:{strategy}:{reactive}")
        backends.append((backend, ray_address))
        value = FAKE[(planner, strategy)]
        return [
            ScenarioScore(f"t{c.seed}", c.scenario_type, planner, reactive, dict.fromkeys(METRIC_NAMES, 1.0), value)
            for c in cases
        ]

    return run


def test_evaluations_are_kept_and_the_report_shows_their_means(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: List[str] = []
    backends: List[Tuple[str, Optional[str]]] = []
    monkeypatch.setattr(suite_module, "run_suite", _fake_run_suite(calls, backends))
    plan = _plan(tmp_path, strategies=("none", "cluster"), modes=("flowdrive",), reactive=(False,), per_type=1)
    plan = replace(plan, backend="ray", ray_address="ray://head:10001")  # passed through; the fake needs no Ray
    for strategy in plan.strategies:
        (tmp_path / strategy).mkdir()
        (tmp_path / strategy / "model.pt").write_bytes(b"")
    items = [
        Evaluation("constant_velocity", None, False),
        Evaluation("flowdrive", "none", False),
        Evaluation("flowdrive", "cluster", False),
    ]
    paths = [evaluate(plan, item, progress=False) for item in items]
    assert [p.name for p in paths] == [
        "baseline-constant_velocity-nr-first1.json",
        "none-flowdrive-nr-first1.json",
        "cluster-flowdrive-nr-first1.json",
    ]
    evaluate(plan, items[1], progress=False)  # exists: not run again
    assert calls == ["constant_velocity:None:False", "flowdrive:none:False", "flowdrive:cluster:False"]
    assert backends == [("ray", "ray://head:10001")] * 3
    stored = json.loads(paths[2].read_text())
    assert stored["meta"]["scenarios"] == 15 and stored["types"]["all"]["score"] == pytest.approx(0.75)
    report = render_report(plan, ["flowdrive ablation --root R"])
    assert "| constant velocity | 0.250 |" in report
    assert "| FlowDrive⁻ (no balancing) | 0.500 |" in report and "| cluster-based | 0.750 |" in report
    assert "| changing_lane | 0.250 | 0.500 | 0.750 |" in report
    assert "flowdrive ablation --root R" in report and "first 1 of each type" in report
    whole_suite = _plan(tmp_path, strategies=("none", "cluster"), modes=("flowdrive",), reactive=(False,))
    with pytest.raises(FileNotFoundError, match="no evaluations"):
        render_report(whole_suite, [])  # the subset's files are not the whole suite's


def test_evaluating_an_untrained_strategy_names_the_missing_model(tmp_path: Path) -> None:
    plan = _plan(tmp_path, strategies=("none",))
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "none" / "model.pt")):
        evaluate(plan, Evaluation("flowdrive", "none", False), progress=False)


def test_report_without_evaluations_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no evaluations"):
        render_report(_plan(tmp_path), [])


def test_cli_rejects_training_without_data(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["ablation", "--root", str(tmp_path), "--stage", "train"]) == 1
    assert "no training data" in capsys.readouterr().err
    assert main(["ablation", "--root", str(tmp_path), "--stage", "report", "--agents", "x"]) == 1
    assert "--agents" in capsys.readouterr().err


def test_cli_refuses_per_type_below_one(tmp_path: Path) -> None:
    for value in ("0", "-1"):
        with pytest.raises(SystemExit, match=f"flowdrive ablation: --per-type expected an integer >= 1, got {value}"):
            main(["ablation", "--root", str(tmp_path), "--stage", "report", "--per-type", value])
