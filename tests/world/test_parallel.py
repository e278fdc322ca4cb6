"""The worker backends: results in task order, configured workers, the clear error without Ray, and (where Ray is
installed) Ray giving the pool's per-scenario scores and exported files."""

from __future__ import annotations

import logging
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import List

import pytest

from flowdrive_planner.world.parallel import RAY_HINT, check_backend, map_tasks
from flowdrive_planner.world.simulation.suite import load_suite, run_suite
from flowdrive_planner.world.synthetic.export import ExportConfig, export_dataset

# Tasks for ``eval`` (a builtin, picklable everywhere): the task index and the worker's torch thread count.
THREAD_TASKS = [f"({i}, __import__('torch').get_num_threads())" for i in range(4)]
TYPES = ["stopping_with_lead", "changing_lane", "following_lane_with_lead"]


def test_the_pool_keeps_task_order_and_configures_its_workers() -> None:
    assert list(map_tasks(abs, [-3, 2, -1], threads=None)) == [3, 2, 1]  # in this process
    # Two spawned workers of three torch threads each (not torch's default here, nor OMP_NUM_THREADS=1).
    assert list(map_tasks(eval, THREAD_TASKS, workers=2, threads=3)) == [(i, 3) for i in range(4)]


def test_bad_workers_and_backends_raise_at_the_call() -> None:
    with pytest.raises(ValueError, match=r"map_tasks\.workers"):
        map_tasks(abs, [1], workers=0)
    with pytest.raises(ValueError, match="backend"):
        map_tasks(abs, [1], backend="dask")


def test_ray_without_ray_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails, installed or not
    assert 'pip install "flowdrive-planner[ray]"' in RAY_HINT
    with pytest.raises(ImportError, match="flowdrive-planner\\[ray\\]"):
        check_backend("ray")
    with pytest.raises(ImportError, match="flowdrive-planner\\[ray\\]"):
        map_tasks(abs, [1], backend="ray")
    check_backend("pool")  # the default needs nothing


def test_ray_starts_a_local_ray_keeps_order_and_configures_its_workers() -> None:
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    assert list(map_tasks(eval, THREAD_TASKS, workers=2, backend="ray", threads=3)) == [(i, 3) for i in range(4)]
    assert not ray.is_initialized()  # the local Ray it started is shut down


def _files(folder: Path) -> List[bytes]:
    return [path.read_bytes() for path in sorted(folder.iterdir())]


def test_ray_gives_the_pools_scenario_scores_and_exported_files(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    try:
        cases, _ = load_suite("synthetic-val", per_type=1, only_types=TYPES)
        assert sorted(case.scenario_type for case in cases) == sorted(TYPES)
        pool = run_suite(cases, "constant_velocity", workers=2, progress=False)
        remote = run_suite(cases, "constant_velocity", workers=2, progress=False, backend="ray")
        assert [asdict(item) for item in remote] == [asdict(item) for item in pool]
        assert [item.scenario_type for item in remote] == [case.scenario_type for case in cases]  # case order
        assert ray.is_initialized()  # an initialized Ray is left as it is

        config = ExportConfig(num_scenarios=3, first_seed=5, scenarios_per_shard=1, instant_stride_s=5.0, workers=2)
        export_dataset(tmp_path / "pool", config, progress=False)
        export_dataset(tmp_path / "ray", replace(config, backend="ray"), progress=False)
        assert len(_files(tmp_path / "pool")) == 4  # 3 shards + index.json
        assert _files(tmp_path / "ray") == _files(tmp_path / "pool")
    finally:
        ray.shutdown()
