"""Run independent tasks (one per object) on local processes or on Ray, through one code path.

`run_tasks(fn, tasks, ...)` yields `(task, result)` pairs as they complete. `fn` must be a
top-level function and tasks picklable. Order of completion is not deterministic, so callers
write each result to its own file (or sort afterwards): artefacts never depend on scheduling.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

from tqdm import tqdm

ExecutorName = Literal["local", "ray"]


def resolve_workers(workers: int) -> int:
    """0 means 'all cores'."""
    return max(1, mp.cpu_count() if workers == 0 else workers)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a stage, with a message saying what was kept (the CLIs print it, exit 130)."""


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _worker_init(parent_pid: int) -> None:
    """In each pool process: die with the parent (a SIGKILL of the stage leaves no orphans behind,
    Linux only) and leave Ctrl-C to the parent, which stops the pool itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died while this process was starting up
        os._exit(1)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the running workers now (their objects are redone on
    the next run: every output is written atomically, so nothing half-written is kept)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _local(fn: Callable, tasks: list, workers: int) -> Iterator[tuple[Any, Any]]:
    if workers == 1:  # in-process: easiest to debug, and what 'per core' benchmarks measure
        for t in tasks:
            yield t, fn(t)
        return
    # spawn: MuJoCo, embree and CoACD hold native threads; forking them is not safe.
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        futures = {pool.submit(fn, t): t for t in tasks}
        for f in as_completed(futures):
            yield futures[f], f.result()
    except BaseException:  # Ctrl-C, an error, or the caller stopped iterating: stop at once
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _ray(
    fn: Callable, tasks: list, workers: int, ray_address: str | None
) -> Iterator[tuple[Any, Any]]:
    try:
        import ray
    except ImportError:
        raise RuntimeError(
            "executor 'ray' needs the optional extra: pip install 'opengraspgen[ray]'"
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if ray_address:
            ray.init(address=ray_address, **kwargs)
        else:  # a local instance sized like the local executor
            ray.init(num_cpus=workers, **kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=2)(fn)
        pending = {remote.remote(t): t for t in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


def run_tasks(
    fn: Callable,
    tasks: Iterable,
    executor: ExecutorName = "local",
    workers: int = 0,
    desc: str = "tasks",
    ray_address: str | None = None,
    progress: bool = True,
) -> Iterator[tuple[Any, Any]]:
    tasks = list(tasks)
    workers = min(resolve_workers(workers), max(1, len(tasks)))
    if executor == "local":
        it = _local(fn, tasks, workers)
    elif executor == "ray":
        it = _ray(fn, tasks, workers, ray_address)
    else:
        raise ValueError(f"unknown executor {executor!r}: use 'local' or 'ray'")
    yield from tqdm(it, total=len(tasks), desc=desc, unit="obj", disable=not progress or not tasks)


def run_shard_tasks(
    fn: Callable,
    tasks: list,
    done: list[str],
    out_dir: Path,
    desc: str,
    executor: ExecutorName = "local",
    workers: int = 0,
    ray_address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """`run_tasks` for a stage that writes one shard per object and resumes (`label`,
    `resimulate`): each task has a `.record.id`, each result an `.error`; returns the results by
    object id. Ctrl-C stops the workers and says how many objects have their shard (`done`, kept
    from an earlier run, plus the ones finished now) and how many are left for the next run."""
    results: dict[str, Any] = {}
    try:
        for task, res in run_tasks(fn, tasks, executor, workers, desc, ray_address, progress):
            results[task.record.id] = res
    except KeyboardInterrupt:
        kept = len(done) + sum(not r.error for r in results.values())
        total = len(done) + len(tasks)
        raise Interrupted(
            f"{desc}: interrupted; {kept} of {total} objects have their shard in {out_dir} "
            f"(kept), {total - kept} left: run the stage again to resume"
        ) from None
    return results
