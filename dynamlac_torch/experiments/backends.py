"""Where a sweep's cells run: a local process pool (default) or a Ray cluster.

A *task* is one run directory to finish (a cell, or a shard of a cell's seeds): its
``RunConfig`` and its directory. Both backends run every task, report each failure with the
task's name and go on with the others; :func:`run_tasks` returns the failures.

Ray (``pip install "dynamlac-torch[ray]"``): one task per run directory (``num_cpus=1``),
submitted largest first, retried ``retries`` times when its worker dies. Where the sweep
directory is on a filesystem the workers share (the same machine, NFS, ...), a task writes into
it directly, so a retried task resumes from its own last checkpoint. Elsewhere (a worker that
cannot see the directory: the driver's token file is missing there) the task runs in a local
temporary directory and returns its result files, which the driver writes atomically; a retried
task then starts the run again.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import secrets
import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from ..numerics import set_reproducible_numerics
from .files import atomic_write_text
from .runner import RunConfig, run

__all__ = ["BACKENDS", "Task", "run_tasks"]

BACKENDS = ("local", "ray")
#: the files a finished run directory consists of (checkpoints are not moved between machines)
RESULT_FILES = ("config.json", "curves.csv", "summary.json")
TOKEN_FILE = ".dynamlac-sweep-token"


@dataclass(frozen=True)
class Task:
    """One run directory of a sweep: a cell or a shard of one."""

    name: str
    config: dict
    out_dir: str

    @property
    def size(self) -> int:
        """Work estimate: learners × episodes × (1 + P)."""
        c = self.config
        return len(c["seeds"]) * c["episodes"] * (1 + (c.get("planning_steps") or 0))


def sweep_root(out_dir: str) -> str:
    """The sweep directory of a task directory ``SWEEP/cells/<cell>[/shards/<shard>]``."""
    head, sep, _ = os.path.abspath(out_dir).rpartition(os.sep + "cells" + os.sep)
    return head if sep else os.path.dirname(os.path.abspath(out_dir))


def _run_task(config: dict, out_dir: str, logger: str | None, group: str | None) -> str:
    set_reproducible_numerics()
    # One logger run per task, under the sweep's logs/ folder, named after the task.
    sweep_dir = sweep_root(out_dir)
    run(
        RunConfig.from_dict(config),
        out_dir,
        logger=logger,
        logger_name=os.path.basename(out_dir),
        logger_group=group,
        log_dir=sweep_dir,
    )
    return out_dir


def run_tasks(
    tasks: Sequence[Task],
    *,
    backend: str = "local",
    jobs: int = 2,
    address: str | None = None,
    retries: int = 3,
    logger: str | None = None,
    group: str | None = None,
    on_done: Callable[[Task], None] | None = None,
) -> dict[str, str]:
    """Run ``tasks``; returns ``{task name: error}`` for those that failed (empty: all done).

    Args:
        backend: ``local`` (a pool of ``jobs`` fresh processes, one per task) or ``ray``.
        address: Ray only: a cluster to join (``auto``, ``HOST:PORT``; default ``RAY_ADDRESS``
            or, unset, a local Ray started with ``jobs`` CPUs).
        retries: Ray only: how often a task whose worker died is run again.
        on_done: called with each task that finished.
    """
    if backend == "local":
        return _run_local(tasks, jobs, logger, group, on_done)
    if backend == "ray":
        return _run_ray(tasks, jobs, address, retries, logger, group, on_done)
    raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")


def _run_local(tasks, jobs, logger, group, on_done) -> dict[str, str]:
    failed: dict[str, str] = {}

    def settle(t: Task, get) -> bool:
        """Record the outcome of ``get()`` for ``t``; False when its worker process died."""
        try:
            get()
        except BrokenProcessPool:
            return False
        except Exception as err:  # reported with the task's name; the others go on
            failed[t.name] = f"{type(err).__name__}: {err}"
            return True
        if on_done is not None:
            on_done(t)
        return True

    if jobs == 1:
        for t in tasks:
            settle(t, lambda t=t: _run_task(t.config, t.out_dir, logger, group))
        return failed
    ctx = mp.get_context("spawn")
    broken: list[Task] = []
    # A fresh process per task: nothing (memory included) carries over between cells.
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, max_tasks_per_child=1) as pool:
        futures = {
            pool.submit(_run_task, t.config, t.out_dir, logger, group): t
            for t in sorted(tasks, key=lambda t: -t.size)
        }
        for fut in as_completed(futures):
            if not settle(futures[fut], fut.result):
                broken.append(futures[fut])  # a worker died: the pool's unfinished tasks fail
    # A dead worker takes the pool's other unfinished tasks with it: run each of them again
    # alone (from its checkpoint), so that only the task that kills its worker fails.
    for t in broken:
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
            fut = pool.submit(_run_task, t.config, t.out_dir, logger, group)
            if not settle(t, fut.result):
                failed[t.name] = "BrokenProcessPool: its worker process died"
    return failed


def _ray_task(
    config: dict, out_dir: str, token_path: str, token: str, logger, group
) -> dict[str, str] | None:
    """Run one task on a Ray worker: in place where the sweep directory is shared (None), else
    in a temporary directory whose result files are returned."""
    try:
        with open(token_path) as f:
            shared = f.read().strip() == token
    except OSError:
        shared = False
    if shared:
        _run_task(config, out_dir, logger, group)
        return None
    with tempfile.TemporaryDirectory() as tmp:
        _run_task(config, tmp, None, None)
        files = {}
        for name in RESULT_FILES:
            with open(os.path.join(tmp, name)) as f:
                files[name] = f.read()
        return files


def import_ray():
    """``import ray``, or an ImportError that names the extra to install."""
    try:
        import ray
    except ImportError as err:
        raise ImportError("--backend ray needs Ray: pip install 'dynamlac-torch[ray]'") from err
    return ray


def _run_ray(tasks, jobs, address, retries, logger, group, on_done) -> dict[str, str]:
    ray = import_ray()
    address = address or os.environ.get("RAY_ADDRESS")
    started = not ray.is_initialized()
    if started:
        # A local Ray gets ``jobs`` CPUs; every worker gets MKL's reproducible mode (it is set
        # by the package's import too, but only before MKL starts; a worker's may have).
        kwargs = {"address": address} if address else {"num_cpus": jobs}
        ray.init(
            **kwargs,
            log_to_driver=False,
            include_dashboard=False,
            runtime_env={"env_vars": {"MKL_CBWR": os.environ.get("MKL_CBWR", "AUTO,STRICT")}},
        )
    try:
        remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(_ray_task)
        token = secrets.token_hex(16)
        refs = {}
        for t in sorted(tasks, key=lambda t: -t.size):
            token_path = os.path.join(sweep_root(t.out_dir), TOKEN_FILE)
            atomic_write_text(token_path, token)
            refs[remote.remote(t.config, t.out_dir, token_path, token, logger, group)] = t
        failed: dict[str, str] = {}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            t = refs[ready[0]]
            try:
                files = ray.get(ready[0])
            except Exception as err:  # a task error, or a worker that died more than retries
                failed[t.name] = f"{type(err).__name__}: {_first_line(err)}"
                continue
            if files is not None:
                os.makedirs(t.out_dir, exist_ok=True)
                # summary.json last: a half-written cell is never taken for a finished one.
                for name in RESULT_FILES:
                    atomic_write_text(os.path.join(t.out_dir, name), files[name])
            if on_done is not None:
                on_done(t)
        return failed
    finally:
        if started:
            ray.shutdown()


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else repr(err)
