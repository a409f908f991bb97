"""Where sweep points run: in this process, on a pool of local processes, or on a Dask cluster.

Every backend takes the same tasks ``(base, point)`` for :func:`~teleop_mj.apps.sweep.point.evaluate` and
yields outcomes *as they complete* (any order); the table is sorted at the end, so the written
``results.csv`` does not depend on the backend. Workers are long-lived processes: each imports the package
once and runs many points.

- :class:`Serial`: this process, in order (``--workers 1``).
- :class:`LocalPool`: ``concurrent.futures.ProcessPoolExecutor`` on the ``forkserver`` context (``spawn``
  where there is none); the fork server preloads the simulator, so a worker starts in milliseconds.
  Workers die with the sweep: each watches the sweep's process (a pidfd, or polling where there is none)
  and exits when it is gone, even after a SIGKILL that left no time to stop them, and asks the kernel for
  SIGKILL when its own parent (the fork server) dies (``PR_SET_PDEATHSIG``); the fork server and the
  resource tracker then exit as their last client goes. The fork server starts with ``PYTHONSAFEPATH``
  (no current folder on ``sys.path``), so a user's ``concurrent.py`` or ``numpy.py`` in the working folder
  is never imported by a worker; the package's own folder is put on ``PYTHONPATH`` when it is not
  installed.
- :class:`DaskBackend`: a running ``distributed`` scheduler (``--scheduler tcp://host:8786``), optional
  extra ``teleop-mj[dask]``. The workers must be able to import ``teleop_mj``.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import select
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Iterator

from teleop_mj.errors import ConfigError
from teleop_mj.apps.sweep.grid import Point
from teleop_mj.apps.sweep.point import evaluate, warm
from teleop_mj.apps.sweep.lockstep import evaluate_batch

__all__ = ["Backend", "Serial", "LocalPool", "DaskBackend", "default_workers", "make_backend"]

Task = tuple[dict, Point]
#: A lockstep task: the base config and a batch of points (:func:`~teleop_mj.apps.sweep.lockstep.batches`).
BatchTask = tuple[dict, tuple[Point, ...]]


def _call(task, *, batch: bool, **kw) -> list[dict[str, Any]]:
    """The outcomes of one task: a point (:func:`evaluate`) or a batch (:func:`evaluate_batch`)."""
    base, what = task
    return evaluate_batch(base, what, **kw) if batch else [evaluate(base, what, **kw)]


_PR_SET_PDEATHSIG = 1


def _die_with_parent_process() -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux; a no-op elsewhere)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def watch_owner(pid: int, *, poll_s: float = 0.5) -> threading.Thread | None:
    """Exit this process (``os._exit(1)``) as soon as process ``pid`` is gone, from a daemon thread.

    Waits on a pidfd (Linux >= 5.3: woken by the kernel, no polling), else polls ``os.kill(pid, 0)``
    every ``poll_s`` seconds. Returns the thread, or None after exiting at once if ``pid`` is already gone.
    """
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):
        fd = None

    def wait_pidfd() -> None:
        select.select([fd], [], [])  # readable when the process has exited
        os._exit(1)

    def poll() -> None:
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass
            time.sleep(poll_s)

    thread = threading.Thread(target=wait_pidfd if fd is not None else poll, name="teleop-mj-owner-watch",
                              daemon=True)
    thread.start()
    return thread


def _worker_init(owner: int) -> None:
    """Pool worker start: Ctrl-C is the parent's to handle (it cancels the pool); die with the sweep
    process ``owner`` and with the fork server; then warm the imports."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent_process()
    if os.getppid() == 1:  # the parent died before the request above: nobody is left to serve
        os._exit(1)
    watch_owner(owner)
    warm()


@contextlib.contextmanager
def _safe_child_environment() -> Iterator[None]:
    """Environment for the fork server's interpreter: no current folder on ``sys.path``
    (``PYTHONSAFEPATH``, Python >= 3.11), and this package's folder on ``PYTHONPATH`` when it is not
    importable without the current folder (a source checkout run as ``python -m``)."""
    import teleop_mj

    saved = {k: os.environ.get(k) for k in ("PYTHONSAFEPATH", "PYTHONPATH")}
    os.environ["PYTHONSAFEPATH"] = "1"
    root = str(Path(teleop_mj.__file__).resolve().parents[1])
    parts = [p for p in (saved["PYTHONPATH"] or "").split(os.pathsep) if p]
    if not any(Path(p).resolve() == Path(root) for p in parts if p) and not _installed(root):
        os.environ["PYTHONPATH"] = os.pathsep.join([root] + parts)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _installed(root: str) -> bool:
    """Whether ``root`` (the folder holding ``teleop_mj``) is one of the interpreter's own site folders."""
    import site

    sites = set(site.getsitepackages()) | {site.getusersitepackages()}
    return any(Path(s).resolve() == Path(root) for s in sites if s)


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

    def run(self, tasks: list[Task] | list[BatchTask], *, name: str, rrd_dir: str | None,
            fixed: Point = (), batch: bool = False) -> Iterator[dict[str, Any]]:
        """Outcomes of :func:`~teleop_mj.apps.sweep.point.evaluate` (``fixed``: the sweep's ``--set`` pairs);
        ``batch``: the tasks are batches, run by :func:`~teleop_mj.apps.sweep.lockstep.evaluate_batch`,
        and their outcomes are yielded batch by batch."""
        raise NotImplementedError

    def close(self, *, abort: bool = False) -> None:
        """Stop the workers; pending tasks are cancelled (``abort``: running ones too, where possible)."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Serial(Backend):
    name = "serial"

    def run(self, tasks, *, name, rrd_dir, fixed=(), batch=False):
        warm()
        for task in tasks:
            yield from _call(task, batch=batch, name=name, rrd_dir=rrd_dir, fixed=fixed)


class LocalPool(Backend):
    """``workers`` local processes. At most ``2 * workers`` tasks are in flight, so an interrupted sweep
    wastes little and the order of completion stays close to the grid's."""

    name = "processes"

    def __init__(self, workers: int) -> None:
        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(["teleop_mj.core.loop", "teleop_mj.apps.sweep.point", "teleop_mj.apps.sweep.preload"])
            from multiprocessing import forkserver

            with _safe_child_environment():
                forkserver.ensure_running()  # started now, with the safe environment (not at the first submit)
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                         initargs=(os.getpid(),))

    def run(self, tasks, *, name, rrd_dir, fixed=(), batch=False):
        queue = iter(tasks)
        pending = set()

        def fill() -> None:
            while len(pending) < 2 * self.workers:
                task = next(queue, None)
                if task is None:
                    return
                pending.add(self._pool.submit(_call, task, batch=batch, name=name, rrd_dir=rrd_dir, fixed=fixed))

        fill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                pending.discard(future)
            fill()
            for future in done:
                yield from future.result()  # a broken pool raises here: the sweep stops, the rows stay

    def close(self, *, abort: bool = False) -> None:
        """Stop the pool; ``abort`` (SIGTERM, Ctrl-C, an error) kills the running points instead of
        waiting for them (their rows are not written; a resumed sweep runs them again)."""
        if abort:
            for process in list(getattr(self._pool, "_processes", {}).values()):
                with contextlib.suppress(OSError, AttributeError):
                    process.kill()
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

    def run(self, tasks, *, name, rrd_dir, fixed=(), batch=False):
        from distributed import as_completed

        self._client.run(warm)
        futures = [self._client.submit(_call, task, batch=batch, name=name, rrd_dir=rrd_dir, fixed=fixed, pure=False)
                   for task in tasks]
        try:
            for future in as_completed(futures, loop=self._client.loop):  # our client, not a default one
                yield from future.result()
        finally:
            self._client.cancel([f for f in futures if not f.done()])

    def close(self, *, abort: bool = False) -> None:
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
