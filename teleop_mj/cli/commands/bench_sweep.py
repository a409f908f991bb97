"""``teleop-mj bench-sweep``: sweep throughput of both engines on 1 vs N local workers, the lockstep kernel
over many worlds, and the time of a full stability map on each engine.

1. Throughput: ``--points`` experiments of ``--duration`` s (the seed contact scenario with the
   architecture's registry example, as ``teleop-mj bench`` uses; the points differ in
   ``environment.stiffness`` and ``channel.delay``) run in this process (1 worker) and on a pool of
   ``--workers`` processes, by the process engine (one point per task) and by the lockstep engine
   (batches of ``--worlds`` worlds, :mod:`teleop_mj.apps.sweep.lockstep`). Points per second are reported
   *warm* (workers started and through one task each, what a long sweep sees) and *cold* (including the
   start of the pool), with µs per world-step: of the loop (the rows' ``us_per_step``, median) and all
   in (workers x wall time / (points x steps)).
2. Kernel: ``--kernel-worlds`` points as the worlds of one model, the loop alone
   (:meth:`teleop_mj.core.worlds.Worlds.run` without results): µs per world-step.
3. Full map: ``teleop-mj sweep`` end to end (plan, pool, CSV) over ``--delays`` values of
   ``channel.delay`` from 0 to ``--max-delay`` samples times ``--stiffnesses`` values of
   ``environment.stiffness`` from 100 to 5000 N/m, on ``--workers`` processes, into a temporary
   directory, with each engine, and the ratio of their times.

The load average is printed before and after: on a shared machine other jobs take cores and lower the
figures, the parallel ones most.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import yaml

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.errors import ConfigError
from teleop_mj.apps.bench import SEED_BASE

__all__ = ["register", "scenario", "throughput", "kernel", "full_map"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench-sweep",
                       help="sweep points/s and us per world-step of both engines, and each engine's full-map time")
    p.add_argument("--arch", default="pp", help="architecture (default pp)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per point (default 20)")
    p.add_argument("--points", type=int, default=128,
                   help="points of the throughput test (default 128: four lockstep batches)")
    p.add_argument("--workers", type=int, default=2, help="processes of the parallel runs (default 2)")
    p.add_argument("--delays", type=int, default=20, help="channel.delay values of the map (default 20)")
    p.add_argument("--max-delay", type=int, default=400, help="largest channel.delay [samples] (default 400)")
    p.add_argument("--stiffnesses", type=int, default=20, help="environment.stiffness values (default 20)")
    p.add_argument("--worlds", type=int, default=None, metavar="N",
                   help="worlds per lockstep batch (default: the sweep's, teleop_mj.apps.sweep.lockstep.BATCH_WORLDS)")
    p.add_argument("--kernel-worlds", type=int, default=128, metavar="N",
                   help="worlds of the kernel measurement (default 128; 0 skips it)")
    p.add_argument("--engine", choices=("both", "lockstep", "process"), default="both",
                   help="the engines measured (default both)")
    p.add_argument("--no-map", action="store_true", help="skip the full-map timing")
    p.set_defaults(func=_main)


def scenario(arch: str, *, duration: float) -> dict:
    """The seed contact scenario for ``arch`` as a config mapping (no ``extends``)."""
    if arch not in couplings.registered():
        raise ConfigError(f"--arch: unknown architecture {arch!r} "
                                 f"(one of: {', '.join(sorted(couplings.registered()))})")
    data = config.loading._resolve_extends(SEED_BASE)
    data = config.loading._merge(data, {"architecture": {"type": arch}})
    data = config.loading._merge(data, couplings.registered()[arch].example)
    data = config.loading._merge(data, {"sim": {"duration": duration}})
    config.load_dict(data, name=f"bench_sweep_{arch}")
    return data


def _axis_points(points: int) -> list:
    """``points`` sweep points over stiffness (100..5000 N/m) and delay (0..400 samples), spread evenly."""
    return [(("environment.stiffness", 100.0 + 4900.0 * i / max(points - 1, 1)), ("channel.delay", (i * 37) % 401))
            for i in range(points)]


def throughput(base: dict, *, points: int, workers: int, engine: str = "process",
               worlds: int | None = None) -> dict[str, float]:
    """Points per second of ``points`` points on ``workers`` (1: this process) with ``engine``.

    Returns ``warm_pps``, ``cold_pps`` [points/s], ``start_s`` (pool start and warm-up) [s], ``point_s``
    (median wall time of one point inside its worker; a lockstep world's share of its batch) [s],
    ``occupancy`` (sum of the points' worker wall times over ``workers`` x the batch's wall time: 1.0
    means no worker ever waited for work), ``us_loop`` (median ``us_per_step`` of the rows: the loop's µs
    per world-step) and ``us_all`` (``workers`` x warm wall time / world-steps [µs]).
    """
    from teleop_mj.apps.sweep import LocalPool, Serial
    from teleop_mj.apps.sweep.lockstep import BATCH_WORLDS

    pts = _axis_points(points)
    lock = engine == "lockstep"
    n = worlds or BATCH_WORLDS
    tasks = [(base, tuple(pts[i:i + n])) for i in range(0, points, n)] if lock else [(base, p) for p in pts]
    t0 = time.perf_counter()
    backend = Serial() if workers == 1 else LocalPool(workers)
    with backend:
        # Warm-up: one task per worker (imports, first model compile), not counted in warm figures.
        warm_pts = [(("environment.stiffness", 150.0 + i),) for i in range(workers)]
        warm_tasks = [(base, (p,)) for p in warm_pts] if lock else [(base, p) for p in warm_pts]
        list(backend.run(warm_tasks, name="bench", rrd_dir=None, batch=lock))
        t1 = time.perf_counter()
        done = list(backend.run(tasks, name="bench", rrd_dir=None, batch=lock))
        t2 = time.perf_counter()
    bad = [o["error"] for o in done if o["error"]]
    if bad:
        raise RuntimeError(f"bench-sweep: a point failed: {bad[0]}")
    warm = points / (t2 - t1)
    cold = (points + workers) / (t2 - t0)  # from the pool's start, the warm-up points counted as points
    walls = sorted(o["wall_s"] for o in done)
    occupancy = sum(walls) / (workers * (t2 - t1))
    loops = sorted(o["metrics"]["us_per_step"] for o in done)
    steps = sum(o["metrics"]["steps"] for o in done)
    return {"warm_pps": warm, "cold_pps": cold, "start_s": t1 - t0, "point_s": walls[len(walls) // 2],
            "occupancy": occupancy, "us_loop": loops[len(loops) // 2], "us_all": workers * (t2 - t1) / steps * 1e6}


def kernel(base: dict, *, worlds: int, repeat: int = 3) -> dict[str, float]:
    """The lockstep kernel alone: ``worlds`` points (:func:`_axis_points`) as the worlds of one model (models
    of at most ``core.worlds.TILE``), the loop without results, best of ``repeat`` new builds
    (:func:`teleop_mj.apps.bench.kernel_us`). ``us`` [µs per world-step], ``build_s`` (channels, model;
    the best; the configs are loaded once, before) [s]."""
    from teleop_mj import config as cfg
    from teleop_mj.apps.bench import kernel_us

    exps = [cfg.load_dict(cfg.apply_overrides(base, list(p)), name="bench") for p in _axis_points(worlds)]
    us, build, _, _ = kernel_us(exps, repeat=repeat)
    return {"us": us, "build_s": build}


def full_map(base: dict, *, delays: int, max_delay: int, stiffnesses: int, workers: int,
             engine: str = "process", worlds: int | None = None) -> dict[str, float]:
    """Wall time of ``teleop-mj sweep --engine ENGINE`` over delay x stiffness (end to end) and its
    outcome counts."""
    from teleop_mj.apps.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "bench_sweep.yaml"
        cfg.write_text(yaml.safe_dump(base, sort_keys=False))
        grid = [f"channel.delay=0:{max_delay}:{delays}", f"environment.stiffness=100.0:5000.0:{stiffnesses}"]
        t0 = time.perf_counter()
        extra = {"worlds": worlds} if worlds else {}
        s = run_sweep(cfg, grid=grid, out=Path(tmp) / "out", workers=workers, progress=False, engine=engine, **extra)
        wall = time.perf_counter() - t0
    return {"wall_s": wall, "points": s.total, "unstable": s.unstable, "errors": s.errors}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _main(args: argparse.Namespace) -> int:
    if args.points < 1 or args.workers < 1:
        raise ConfigError("--points/--workers: must be >= 1")
    if args.worlds is not None and args.worlds < 1:
        raise ConfigError(f"--worlds: must be >= 1 (got {args.worlds})")
    if args.kernel_worlds < 0:
        raise ConfigError(f"--kernel-worlds: must be >= 0 (got {args.kernel_worlds})")
    base = scenario(args.arch, duration=args.duration)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    engines = ("process", "lockstep") if args.engine == "both" else (args.engine,)
    print(f"teleop-mj bench-sweep: {args.arch}, {args.duration:g} s points at 1 kHz; {cores} cores; "
          f"load average {_load()}")
    print(f"{'':<32}{'warm pts/s':>11}{'cold pts/s':>11}{'start s':>9}{'s/point':>9}{'occupancy':>10}"
          f"{'us/ws loop':>11}{'us/ws all':>10}")
    rows = {}
    for engine in engines:
        for workers in sorted({1, args.workers}):
            r = rows[engine, workers] = throughput(base, points=args.points, workers=workers, engine=engine,
                                                   worlds=args.worlds)
            label = f"{engine}, " + ("1 worker (in-process)" if workers == 1 else f"{workers} worker processes")
            print(f"{label:<32}{r['warm_pps']:>11.2f}{r['cold_pps']:>11.2f}{r['start_s']:>9.2f}{r['point_s']:>9.3f}"
                  f"{r['occupancy']:>10.2f}{r['us_loop']:>11.2f}{r['us_all']:>10.2f}")
    for engine in engines:
        one, many = rows[engine, 1], rows[engine, args.workers]
        print(f"{engine} speed-up {args.workers} vs 1: warm {many['warm_pps'] / one['warm_pps']:.2f}x, "
              f"cold {many['cold_pps'] / one['cold_pps']:.2f}x")
    if len(engines) == 2:
        ratio = {w: rows["lockstep", w]["warm_pps"] / rows["process", w]["warm_pps"] for w in (1, args.workers)}
        print(f"lockstep vs process, warm pts/s: {ratio[1]:.2f}x on 1 worker, {ratio[args.workers]:.2f}x "
              f"on {args.workers} (a point taking longer in a worker than in-process means the cores were shared "
              "with other jobs)")
    if args.kernel_worlds and "lockstep" in engines:
        k = kernel(base, worlds=args.kernel_worlds)
        print(f"lockstep kernel, {args.kernel_worlds} worlds of {args.arch} in one model (delays 0..400, walls "
              f"100..5000 N/m): {k['us']:.3f} us per world-step (loop only, best of 3; built in {k['build_s']:.2f} s; "
              "target of issue 15: <= 0.6)")
    if not args.no_map:
        walls = {}
        for engine in engines:
            m = full_map(base, delays=args.delays, max_delay=args.max_delay, stiffnesses=args.stiffnesses,
                         workers=args.workers, engine=engine, worlds=args.worlds)
            walls[engine] = m["wall_s"]
            print(f"full map ({engine}) {args.delays} delays (0..{args.max_delay}) x {args.stiffnesses} stiffnesses "
                  f"(100..5000 N/m) = {m['points']} points on {args.workers} workers: {m['wall_s']:.1f} s wall "
                  f"({m['points'] / m['wall_s']:.2f} pts/s; {m['unstable']} unstable, {m['errors']} errors)")
        if len(walls) == 2:
            print(f"full map lockstep / process time: {walls['lockstep'] / walls['process']:.2f} "
                  "(target of issue 15: <= 0.4)")
    print(f"load average after: {_load()} (other jobs on this machine lower the parallel figures)")
    return 0
