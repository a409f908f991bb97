"""A whole sweep: plan the grid, skip the points already in ``results.csv``, run the rest, write rows.

Resume semantics: a point is identified by the canonical text of its parameter values (floats by
``repr``, see :func:`~teleop_mj.apps.sweep.grid.point_key`). Re-running the same command runs only the points
that have no row yet; rows with an error are kept (and not re-run) unless ``retry_errors``. A row cut by a
kill is dropped and its point runs again. ``sweep.json`` in the output directory holds the base config
(the file resolved, ``--set`` applied) and the grid; resuming with another base config is refused (use
another ``--out``), while adding values to the grid simply runs the new points.

The lockstep engine resumes per batch: the batches are cut from the whole grid
(:func:`~teleop_mj.apps.sweep.lockstep.batches`), a batch with any point missing runs again whole with
the same worlds, and only its missing rows are written, so the table is the uninterrupted sweep's.

All user errors (grid syntax, unknown keys, a base config that is invalid apart from the swept keys) are
raised as :class:`~teleop_mj.errors.ConfigError` *before* the output directory is created.
"""
from __future__ import annotations

import dataclasses

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from teleop_mj import config
from teleop_mj.core import resources
from teleop_mj.errors import ConfigError
from teleop_mj.io.outputs import check_out_dir, claimed
from teleop_mj.core.resources import DEFAULT_MAX_POINTS
from teleop_mj.core.progress import Progress
from teleop_mj.apps.sweep.backends import Backend, make_backend
from teleop_mj.apps.sweep.grid import Axis, Point, format_value, parse_grid, point_key, points
from teleop_mj.apps.sweep.lockstep import BATCH_WORLDS, batches
from teleop_mj.apps.sweep.table import ResultsTable

__all__ = ["Plan", "SweepSummary", "plan", "run_sweep", "default_sweep_out", "MANIFEST", "RESULTS", "ENGINES"]

RESULTS = "results.csv"
MANIFEST = "sweep.json"
#: ``--engine`` values: ``lockstep`` (batches of points as worlds of one model,
#: :mod:`~teleop_mj.apps.sweep.lockstep`) or ``process`` (one point per task).
ENGINES = ("lockstep", "process")


def default_sweep_out(config_path: str | Path) -> Path:
    """``runs/<config stem>_sweep/``."""
    return Path("runs") / f"{Path(config_path).stem}_sweep"


@dataclass(frozen=True)
class Plan:
    """A validated sweep: the base config mapping, its axes and every point (product order)."""

    name: str
    config_path: str
    base: dict
    axes: tuple[Axis, ...]
    points: tuple[Point, ...]
    fixed: Point = ()  # the ``--set`` pairs (already in ``base``; applied again with each point's)

    @property
    def params(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)

    def manifest(self) -> dict[str, Any]:
        return {
            "config": self.config_path,
            "base": self.base,
            "grid": {a.key: [format_value(v) for v in a.values] for a in self.axes},
        }


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did. ``ran``: points run now; ``skipped``: already in the table; ``errors``/``unstable``
    (not settled) and, of those, ``oscillating``/``diverged``: among all rows of this grid; ``wall_s``: time
    of this invocation [s]; ``first_error``: the message of the first failed point in grid order ("" if
    none); ``engine``: ``lockstep`` or ``process``; ``batches``: the lockstep batches run now (0 for the
    process engine); ``note``: why the lockstep engine asked for was not used ("" if it was, or not asked).
    """

    out: Path
    total: int
    ran: int
    skipped: int
    errors: int
    unstable: int
    wall_s: float
    backend: str
    workers: int
    first_error: str = ""
    oscillating: int = 0
    diverged: int = 0
    engine: str = "process"
    batches: int = 0
    note: str = ""


def _names_key(message: str, keys: tuple[str, ...]) -> bool:
    path = message.split(":", 1)[0].strip()
    return any(path == k or path.startswith(k + ".") or k.startswith(path + ".") for k in keys)


def plan(config_path: str | Path, *, grid: list[str], overrides: list[str] = (),
         max_points: int = DEFAULT_MAX_POINTS) -> Plan:
    """Resolve the config, apply ``--set``, parse the grid and check the fixed part of the config.

    Raises:
        ConfigError: a missing/invalid file, a bad ``--set`` or ``--grid``, a grid of more than
            ``max_points`` points, or a base config that is invalid (or over ``sim.max_memory_mb``) for a
            reason other than the swept keys (naming the key).
    """
    from teleop_mj.config.shipped import resolve_config

    path = resolve_config(config_path)  # a file, or the name of a shipped config
    resolved = config.loading._resolve_extends(path)  # the file first: a missing one is the first thing to say
    fixed = config.parse_overrides(list(overrides))
    base = config.apply_overrides(resolved, fixed)
    axes = parse_grid(grid, data=base, fixed=tuple(k for k, _ in fixed), max_points=max_points)
    keys = tuple(a.key for a in axes)
    # A swept ``SECTION.type`` replaces the section point by point: the base's own errors inside it are moot.
    keys += tuple(k.rsplit(".", 1)[0] for k in keys if k.endswith(".type"))
    try:
        resources.check(config.load_dict(base, name=config.default_name(path)))
    except ConfigError as exc:
        # The swept keys may be what makes the base valid (or invalid on purpose, point by point).
        foreign = [m for m in str(exc).split("; ") if not _names_key(m, keys)]
        if foreign:
            raise ConfigError("; ".join(foreign)) from None
    return Plan(name=config.default_name(path), config_path=str(config_path), base=base, axes=axes,
                points=tuple(points(axes)), fixed=tuple(fixed))


def _check_manifest(out: Path, p: Plan) -> None:
    file = out / MANIFEST
    if not file.exists():
        return
    try:
        old = json.loads(file.read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{file}: unreadable; remove it or use another --out") from None
    if json.dumps(old.get("base"), sort_keys=True) != json.dumps(p.base, sort_keys=True):
        raise ConfigError(f"--out {out}: holds a sweep of another base config (file or --set differ); "
                          "use another --out")
    if list(old.get("grid", {})) != list(p.params):
        raise ConfigError(f"--out {out}: holds a sweep over {', '.join(old.get('grid', {}))}, "
                          f"not {', '.join(p.params)}; use another --out")


def _progress(total: int, initial: int) -> Progress:
    """The sweep's progress on stderr from the start: a bar on a terminal, a line every 10 % otherwise."""
    return Progress(total, initial=initial, unit="pt", desc="sweep")


def run_sweep(
    config_path: str | Path,
    *,
    grid: list[str],
    overrides: list[str] = (),
    out: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    rrd: bool = False,
    retry_errors: bool = False,
    max_points: int = DEFAULT_MAX_POINTS,
    progress: bool = True,
    on_outcome: Callable[[dict], None] | None = None,
    engine: str = "lockstep",
    worlds: int = BATCH_WORLDS,
) -> SweepSummary:
    """Run (or resume) a sweep and write ``OUT/results.csv``, sorted in grid order at the end.

    Args:
        config_path: the experiment YAML.
        grid: ``--grid`` items (``KEY=V1,V2`` or ``KEY=START:STOP:N``); the first varies slowest.
        overrides: ``--set`` items applied to every point.
        out: output directory (default ``runs/<config stem>_sweep/``).
        workers: local processes (default: the cores); 1 runs in this process.
        scheduler: a Dask scheduler address; overrides ``workers``.
        rrd: write each point's recording to ``OUT/points/``.
        retry_errors: run again the points whose row has an error.
        max_points: the largest grid expanded (``--max-points``); a larger one is a ConfigError.
        progress: report progress on stderr (:mod:`teleop_mj.core.progress`: a bar on a terminal, a line every
            10 % of the points otherwise); the CLI's ``--quiet`` turns it off.
        on_outcome: called with each outcome as it arrives (tests, benchmarks).
        engine: ``lockstep`` (default): the points that share a model structure run in batches of up to
            ``worlds`` worlds of one MuJoCo model (:mod:`~teleop_mj.apps.sweep.lockstep`), the others one
            by one; ``process``: every point is its own task. The tables agree (docs/sweeps.md).
        worlds: the largest batch of the lockstep engine (also bounded by memory).
    """
    t0 = time.perf_counter()
    if engine not in ENGINES:
        raise ConfigError(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
    if worlds < 1:
        raise ConfigError(f"--worlds: must be >= 1 (got {worlds})")
    p = plan(config_path, grid=grid, overrides=overrides, max_points=max_points)
    out = Path(out) if out is not None else default_sweep_out(config_path)
    check_out_dir(out)
    note = ""
    if engine == "lockstep" and isinstance(p.base.get("master"), dict) and p.base["master"].get("model"):
        # worlds of one model hold the 1-DoF scene (teleop_mj.core.worlds): MJCF devices run one by one
        engine, note = "process", "lockstep not used: MJCF devices (master.model) run one by one"
    with claimed(out):  # a second sweep (or run) into the same directory is refused
        summary = _run(p, out, t0, workers=workers, scheduler=scheduler, rrd=rrd, retry_errors=retry_errors,
                       progress=progress, on_outcome=on_outcome, engine=engine, worlds=worlds)
    return dataclasses.replace(summary, note=note) if note else summary


def _run(p: Plan, out: Path, t0: float, *, workers, scheduler, rrd, retry_errors, progress, on_outcome,
         engine="process", worlds=BATCH_WORLDS) -> SweepSummary:
    _check_manifest(out, p)
    try:
        table = ResultsTable.open(out / RESULTS, p.params)
    except ValueError as exc:
        raise ConfigError(f"--out {out}: {exc}; use another --out") from None
    keys = [point_key(pt) for pt in p.points]
    if len(set(keys)) != len(keys):  # cannot happen after parse_grid's checks; keep the table honest
        raise ConfigError("--grid: two points have the same values")
    if retry_errors:
        for k in [k for k, row in table.rows.items() if row.get("error")]:
            del table.rows[k]
    todo = [pt for pt, k in zip(p.points, keys) if k not in table.rows]
    skipped = len(p.points) - len(todo)
    if engine == "lockstep" and todo:
        # Batches of the whole grid, not of what is left: a resumed sweep runs an unfinished batch with
        # the worlds it had, so its rows are the ones an uninterrupted sweep writes (docs/sweeps.md).
        missing = set(todo)
        tasks = [(p.base, b) for b in batches(p.base, p.points, name=p.name, fixed=p.fixed, worlds=worlds)
                 if missing.intersection(b)]
    else:
        missing = None
        tasks = [(p.base, pt) for pt in todo]

    backend: Backend | None = make_backend(workers=workers, scheduler=scheduler, points=len(tasks)) if todo else None
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST).write_text(json.dumps(p.manifest(), indent=2) + "\n")
    rrd_dir = None
    if rrd:
        rrd_dir = (out / "points").resolve()  # absolute: Dask workers have their own working directory
        rrd_dir.mkdir(exist_ok=True)
    bar = _progress(len(p.points), skipped) if progress and todo else None
    aborted = True
    try:
        if backend is not None:
            for outcome in backend.run(tasks, name=p.name, rrd_dir=str(rrd_dir) if rrd_dir else None,
                                       fixed=p.fixed, batch=missing is not None):
                if missing is not None and outcome["point"] not in missing:
                    continue  # a finished point of a batch run again: its row stays as written
                table.add(point_key(outcome["point"]), outcome)
                if bar is not None:
                    bar.update(bar.done + 1)
                if on_outcome is not None:
                    on_outcome(outcome)
        aborted = False
    finally:
        if backend is not None:
            backend.close(abort=aborted)  # SIGTERM, Ctrl-C, an error: stop the workers now
        if bar is not None:
            bar.close()
        table.finalize(keys)
    rows = [table.rows[k] for k in keys if k in table.rows]
    return SweepSummary(
        out=out,
        total=len(p.points),
        ran=len(todo),
        skipped=skipped,
        errors=sum(bool(r.get("error")) for r in rows),
        unstable=sum(r.get("stable") == "false" for r in rows),
        wall_s=time.perf_counter() - t0,
        backend=backend.name if backend is not None else "none",
        workers=backend.workers if backend is not None else 0,
        first_error=next((r["error"] for r in rows if r.get("error")), ""),
        oscillating=sum(r.get("stability") == "oscillating" for r in rows),
        diverged=sum(r.get("stability") == "diverged" for r in rows),
        engine=engine,
        batches=len(tasks) if missing is not None else 0,
    )
