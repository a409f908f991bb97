"""Where sweep points run: in this process, on a pool of local processes, or on a Dask cluster.

Every backend takes the same tasks ``(base, point)`` for :func:`~teleop_mj.sweep.point.evaluate` and
yields outcomes *as they complete* (any order); the table is sorted at the end, so the written
``results.csv`` does not depend on the backend. Workers are long-lived processes: each imports the package
once and runs many points.

- :class:`Serial`: this process, in order (``--workers 1``).
- :class:`LocalPool`: ``concurrent.futures.ProcessPoolExecutor`` on the ``forkserver`` context (``spawn``
  where there is none); the fork server preloads the simulator, so a worker starts in milliseconds.
- :class:`DaskBackend`: a running ``distributed`` scheduler (``--scheduler tcp://host:8786``), optional
  extra ``teleop-mj[dask]``. The workers must be able to import ``teleop_mj``.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Iterator

from teleop_mj.errors import ConfigError
from teleop_mj.sweep.grid import Point
from teleop_mj.sweep.point import evaluate, warm

__all__ = ["Backend", "Serial", "LocalPool", "DaskBackend", "default_workers", "make_backend"]

Task = tuple[dict, Point]


def _worker_init() -> None:
    """Pool worker start: Ctrl-C is the parent's to handle (it cancels the pool), then warm the imports."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm()


def default_workers() -> int:
    """The CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Backend:
    """Runs tasks and yields their outcomes as they complete. Use as a context manager."""

    name = "backend"
    workers = 1

    def run(self, tasks: list[Task], *, name: str, rrd_dir: str | None,
            fixed: Point = ()) -> Iterator[dict[str, Any]]:
        """Outcomes of :func:`~teleop_mj.sweep.point.evaluate` (``fixed``: the sweep's ``--set`` pairs)."""
        raise NotImplementedError

    def close(self) -> None:
        """Stop the workers; pending tasks are cancelled."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Serial(Backend):
    name = "serial"

    def run(self, tasks, *, name, rrd_dir, fixed=()):
        warm()
        for base, point in tasks:
            yield evaluate(base, point, name=name, rrd_dir=rrd_dir, fixed=fixed)


class LocalPool(Backend):
    """``workers`` local processes. At most ``2 * workers`` tasks are in flight, so an interrupted sweep
    wastes little and the order of completion stays close to the grid's."""

    name = "processes"

    def __init__(self, workers: int) -> None:
        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(["teleop_mj.sim", "teleop_mj.sweep.point"])
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)

    def run(self, tasks, *, name, rrd_dir, fixed=()):
        queue = iter(tasks)
        pending = set()

        def fill() -> None:
            while len(pending) < 2 * self.workers:
                task = next(queue, None)
                if task is None:
                    return
                pending.add(self._pool.submit(evaluate, *task, name=name, rrd_dir=rrd_dir, fixed=fixed))

        fill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                pending.discard(future)
            fill()
            for future in done:
                yield future.result()  # a broken pool raises here: the sweep stops, the rows stay

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskBackend(Backend):
    """Points as Dask tasks on the scheduler at ``address``."""

    name = "dask"

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler: needs the optional dask extra (pip install 'teleop-mj[dask]')") from None
        try:
            self._client = Client(address, set_as_default=False, timeout=10)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {address}: cannot connect ({exc})") from None
        self.workers = max(sum(self._client.nthreads().values()), 1)
        self.address = address

    def run(self, tasks, *, name, rrd_dir, fixed=()):
        from distributed import as_completed

        self._client.run(warm)
        futures = [self._client.submit(evaluate, base, point, name=name, rrd_dir=rrd_dir, fixed=fixed, pure=False)
                   for base, point in tasks]
        try:
            for future in as_completed(futures, loop=self._client.loop):  # our client, not a default one
                yield future.result()
        finally:
            self._client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self._client.close()


def make_backend(*, workers: int | None, scheduler: str | None, points: int) -> Backend:
    """The backend for ``--workers``/``--scheduler``: Dask if a scheduler is given, else in-process for one
    worker, else a local pool of ``min(workers, points)`` processes."""
    if scheduler:
        return DaskBackend(scheduler)
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ConfigError(f"--workers: must be >= 1 (got {workers})")
    workers = min(workers, max(points, 1))
    return Serial() if workers == 1 else LocalPool(workers)
