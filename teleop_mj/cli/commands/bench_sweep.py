"""``teleop-mj bench-sweep``: sweep throughput on 1 vs N local workers, and the time of a full stability map.

1. Throughput: ``--points`` experiments of ``--duration`` s (the seed contact scenario with the
   architecture's registry example, as ``teleop-mj bench`` uses; the points differ in
   ``environment.stiffness``) run in this process (1 worker) and on a pool of ``--workers`` processes.
   Points per second are reported *warm* (workers started and through one point each, what a long sweep
   sees) and *cold* (including the start of the pool), and their ratio.
2. Full map: ``teleop-mj sweep`` end to end (plan, pool, CSV) over ``--delays`` values of
   ``channel.delay`` from 0 to ``--max-delay`` samples times ``--stiffnesses`` values of
   ``environment.stiffness`` from 100 to 5000 N/m, on ``--workers`` processes, into a temporary directory.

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

__all__ = ["register", "scenario", "throughput", "full_map"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench-sweep", help="sweep points/s on 1 vs N workers and the full-map wall time")
    p.add_argument("--arch", default="pp", help="architecture (default pp)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per point (default 20)")
    p.add_argument("--points", type=int, default=24, help="points of the throughput test (default 24)")
    p.add_argument("--workers", type=int, default=2, help="processes of the parallel runs (default 2)")
    p.add_argument("--delays", type=int, default=20, help="channel.delay values of the map (default 20)")
    p.add_argument("--max-delay", type=int, default=400, help="largest channel.delay [samples] (default 400)")
    p.add_argument("--stiffnesses", type=int, default=20, help="environment.stiffness values (default 20)")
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


def throughput(base: dict, *, points: int, workers: int) -> dict[str, float]:
    """Points per second of ``points`` stiffness values on ``workers`` (1: this process).

    Returns ``warm_pps``, ``cold_pps`` [points/s], ``start_s`` (pool start and warm-up) [s], ``point_s``
    (median wall time of one point inside its worker) [s] and ``occupancy`` (sum of the points' worker
    wall times over ``workers`` x the batch's wall time: 1.0 means no worker ever waited for work).
    """
    from teleop_mj.apps.sweep import LocalPool, Serial
    from teleop_mj.apps.sweep.grid import Axis, points as product

    axis = Axis("environment.stiffness", tuple(100.0 + 4900.0 * i / max(points - 1, 1) for i in range(points)))
    tasks = [(base, p) for p in product((axis,))]
    t0 = time.perf_counter()
    backend = Serial() if workers == 1 else LocalPool(workers)
    with backend:
        # Warm-up: one point per worker (imports, first model compile), not counted in warm figures.
        warm_tasks = [(base, ((axis.key, 150.0 + i),)) for i in range(workers)]
        list(backend.run(warm_tasks, name="bench", rrd_dir=None))
        t1 = time.perf_counter()
        done = list(backend.run(tasks, name="bench", rrd_dir=None))
        t2 = time.perf_counter()
    bad = [o["error"] for o in done if o["error"]]
    if bad:
        raise RuntimeError(f"bench-sweep: a point failed: {bad[0]}")
    warm = points / (t2 - t1)
    cold = (points + workers) / (t2 - t0)  # from the pool's start, the warm-up points counted as points
    walls = sorted(o["wall_s"] for o in done)
    occupancy = sum(walls) / (workers * (t2 - t1))
    return {"warm_pps": warm, "cold_pps": cold, "start_s": t1 - t0, "point_s": walls[len(walls) // 2],
            "occupancy": occupancy}


def full_map(base: dict, *, delays: int, max_delay: int, stiffnesses: int, workers: int) -> dict[str, float]:
    """Wall time of ``teleop-mj sweep`` over delay x stiffness (end to end) and its outcome counts."""
    from teleop_mj.apps.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "bench_sweep.yaml"
        cfg.write_text(yaml.safe_dump(base, sort_keys=False))
        grid = [f"channel.delay=0:{max_delay}:{delays}", f"environment.stiffness=100.0:5000.0:{stiffnesses}"]
        t0 = time.perf_counter()
        s = run_sweep(cfg, grid=grid, out=Path(tmp) / "out", workers=workers, progress=False)
        wall = time.perf_counter() - t0
    return {"wall_s": wall, "points": s.total, "unstable": s.unstable, "errors": s.errors}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _main(args: argparse.Namespace) -> int:
    if args.points < 1 or args.workers < 1:
        raise ConfigError("--points/--workers: must be >= 1")
    base = scenario(args.arch, duration=args.duration)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"teleop-mj bench-sweep: {args.arch}, {args.duration:g} s points at 1 kHz; {cores} cores; "
          f"load average {_load()}")
    one = throughput(base, points=args.points, workers=1)
    many = throughput(base, points=args.points, workers=args.workers)
    print(f"{'':<22}{'warm pts/s':>12}{'cold pts/s':>12}{'start s':>10}{'s/point':>10}{'occupancy':>11}")
    for label, r in (("1 worker (in-process)", one), (f"{args.workers} worker processes", many)):
        print(f"{label:<22}{r['warm_pps']:>12.2f}{r['cold_pps']:>12.2f}{r['start_s']:>10.2f}{r['point_s']:>10.3f}"
              f"{r['occupancy']:>11.2f}")
    print(f"speed-up {args.workers} vs 1: warm {many['warm_pps'] / one['warm_pps']:.2f}x, "
          f"cold {many['cold_pps'] / one['cold_pps']:.2f}x (a point taking longer in a worker than "
          f"in-process means the cores were shared with other jobs)")
    if not args.no_map:
        m = full_map(base, delays=args.delays, max_delay=args.max_delay, stiffnesses=args.stiffnesses,
                     workers=args.workers)
        print(f"full map {args.delays} delays (0..{args.max_delay}) x {args.stiffnesses} stiffnesses "
              f"(100..5000 N/m) = {m['points']} points on {args.workers} workers: {m['wall_s']:.1f} s wall "
              f"({m['points'] / m['wall_s']:.2f} pts/s; {m['unstable']} unstable, {m['errors']} errors)")
    print(f"load average after: {_load()} (other jobs on this machine lower the parallel figures)")
    return 0
