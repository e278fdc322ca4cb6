"""One picklable function mapped over tasks on worker processes: a local ``spawn`` process pool (the default) or
Ray (an optional extra, for a cluster).

Both backends give the results in task order and configure every worker process with
:func:`~flowdrive_planner.cpu_runtime.configure_process` (one torch thread by default), so the results depend on
neither the backend nor the number of workers. The function and the tasks must be picklable: a function defined at
the top level of an importable module (Ray workers import it, so on a cluster every node needs this package).

- ``"pool"``: ``workers == 1`` runs the tasks in this process (configured the same way); more workers run them in
  a ``spawn`` pool.
- ``"ray"``: remote tasks of one CPU each, at most ``workers`` of them running at a time. An initialized Ray is
  used as it is; otherwise :func:`map_tasks` connects to ``ray_address`` (or to ``RAY_ADDRESS``) or starts a
  quiet local Ray with ``workers`` CPUs, and shuts down what it started when the map ends.

Ray is imported only when ``backend="ray"`` is asked for; ``pip install "flowdrive-planner[ray]"`` installs it.
"""

from __future__ import annotations

import logging
import os
from multiprocessing import get_context
from typing import Any, Callable, Generator, List, Literal, Optional, Sequence, Tuple, TypeVar, cast

from flowdrive_planner.cpu_runtime import DEFAULT_THREADS, configure_process

__all__ = ["BACKENDS", "Backend", "check_backend", "map_tasks"]

LOGGER = logging.getLogger(__name__)

Backend = Literal["pool", "ray"]
BACKENDS: Tuple[str, ...] = ("pool", "ray")
RAY_HINT = 'backend "ray" needs Ray, an optional extra: pip install "flowdrive-planner[ray]"'

TaskT = TypeVar("TaskT")
ResultT = TypeVar("ResultT")


def check_backend(backend: str) -> None:
    """Raise unless ``backend`` is one of :data:`BACKENDS` and can run here (``"ray"``: Ray is installed).

    Raises:
        ValueError: an unknown backend.
        ImportError: ``"ray"`` without Ray installed (the message names the extra to install).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        _import_ray()


def map_tasks(
    function: Callable[[TaskT], ResultT],
    tasks: Sequence[TaskT],
    workers: int = 1,
    backend: str = "pool",
    threads: Optional[int] = DEFAULT_THREADS,
    ray_address: Optional[str] = None,
) -> Generator[ResultT, None, None]:
    """``function(task)`` for every task, in task order, each result as soon as it and those before it are done.

    Args:
        function: a picklable top-level function.
        tasks: its picklable arguments.
        workers: worker processes (pool) or tasks running at a time (Ray), >= 1.
        backend: ``"pool"`` or ``"ray"`` (module docstring).
        threads: torch threads per worker process (None: leave torch's setting).
        ray_address: the Ray cluster to connect to (``"auto"``, ``"ray://host:10001"``, ...); None: the
            initialized Ray, ``RAY_ADDRESS``, or a new local one. Ignored by the pool.

    Returns:
        A generator; the workers start at its first item and stop when it is exhausted or closed (wrap it in
        :func:`contextlib.closing` where the loop may stop early).

    Raises:
        ValueError: ``workers`` below 1 or an unknown ``backend`` (here, not at the first item).
        ImportError: ``backend="ray"`` without Ray installed.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"map_tasks.workers: expected an int >= 1, got {workers!r}")
    check_backend(backend)
    if backend == "ray":
        return _ray_results(function, list(tasks), workers, threads, ray_address)
    return _pool_results(function, list(tasks), workers, threads)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as error:
        raise ImportError(RAY_HINT) from error
    return ray


def _pool_results(
    function: Callable[[TaskT], ResultT], tasks: List[TaskT], workers: int, threads: Optional[int]
) -> Generator[ResultT, None, None]:
    if workers == 1:
        configure_process(threads)
        yield from map(function, tasks)
        return
    pool = get_context("spawn").Pool(workers, initializer=configure_process, initargs=(threads,))
    finished = False
    try:
        yield from pool.imap(function, tasks)
        finished = True
    finally:
        if finished:
            pool.close()
        else:  # an error or an early stop: the remaining tasks are not wanted
            pool.terminate()
        pool.join()


def _configured_call(function: Callable[[TaskT], ResultT], threads: Optional[int], task: TaskT) -> ResultT:
    """The body of a Ray task: configure the (reused) worker process, then run ``function(task)``."""
    configure_process(threads)
    return function(task)


def _ray_results(
    function: Callable[[TaskT], ResultT],
    tasks: List[TaskT],
    workers: int,
    threads: Optional[int],
    ray_address: Optional[str],
) -> Generator[ResultT, None, None]:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        address = ray_address or os.environ.get("RAY_ADDRESS") or None
        local = {"num_cpus": workers} if address is None else {}
        ray.init(
            address=address,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
            **local,
        )
        started = True
        LOGGER.info("map_tasks: Ray %s", "started locally" if address is None else f"at {address}")
    remote = ray.remote(num_cpus=1)(_configured_call)
    refs: List[Any] = []  # one object reference per submitted task, in task order
    running: List[Any] = []  # the submitted ones not known to be done
    try:
        for index in range(len(tasks)):
            while True:
                while len(refs) < len(tasks) and len(running) < workers:
                    refs.append(remote.remote(function, threads, tasks[len(refs)]))
                    running.append(refs[-1])
                if refs[index] not in running:
                    break
                _, running = ray.wait(running, num_returns=1)
            yield cast(ResultT, ray.get(refs[index]))
            refs[index] = None  # let Ray free the result
    finally:
        if started:
            ray.shutdown()
        else:
            for ref in running:
                ray.cancel(ref)
