"""``teleop-mj sweep CONFIG --grid KEY=V1,V2,... [--grid KEY=START:STOP:N] [--set KEY=VALUE] [--workers N]
[--scheduler ADDRESS] [--engine lockstep|process] [--worlds N] [--out DIR] [--rrd] [--retry-errors]``.

Runs every combination of the grid (first ``--grid`` slowest) and writes ``DIR/results.csv`` (default
``runs/<config stem>_sweep/``), one row per point, appended as points finish and sorted in grid order at
the end; re-running the command runs only the missing points. Progress goes to stderr (a bar on a
terminal, a line every 10 % of the points otherwise) unless ``--quiet``. A failing point is a row with an
error, not a failed sweep: exit 0, and a line on stderr (also with ``--quiet``) says how many of the points
failed. When no point of the grid succeeded the sweep failed: exit 1, with the first error. Bad grid syntax
or keys, a grid over ``--max-points``: exit 2, one line, nothing written. ``--engine lockstep`` (the
default) runs the points that share a model structure in batches of up to ``--worlds`` worlds of one
MuJoCo model, ``process`` one point per task; the tables agree (docs/sweeps.md, "Lockstep engine").
"""
from __future__ import annotations

import argparse
import sys

from teleop_mj.cli.arguments import out_dir_arg
from teleop_mj.core.resources import DEFAULT_MAX_POINTS
from teleop_mj.apps.sweep.lockstep import BATCH_WORLDS

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a grid of experiments in parallel into a resumable results.csv")
    p.add_argument("config", help="experiment YAML file (the base of every point)")
    p.add_argument("--grid", action="append", default=[], required=True, metavar="KEY=V1,V2,...|KEY=START:STOP:N",
                   help="a swept key (repeatable; the product is run). Values are YAML like --set; "
                        "START:STOP:N is N values from START to STOP inclusive (integers for integer keys)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key for every point (repeatable)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed scheduler instead (needs teleop-mj[dask])")
    p.add_argument("--engine", choices=("lockstep", "process"), default="lockstep",
                   help="lockstep (default): points of one model structure run as batches of worlds of one "
                        "MuJoCo model; process: one point per task")
    p.add_argument("--worlds", type=int, default=BATCH_WORLDS, metavar="N",
                   help=f"worlds per lockstep batch at most (default {BATCH_WORLDS}; also bounded by memory)")
    p.add_argument("--out", type=out_dir_arg, default=None, help="output directory (default runs/<config stem>_sweep/)")
    p.add_argument("--rrd", action="store_true", help="also write each point's recording to DIR/points/")
    p.add_argument("--retry-errors", action="store_true", help="run again the points whose row has an error")
    p.add_argument("--max-points", type=int, default=DEFAULT_MAX_POINTS, metavar="N",
                   help=f"refuse a grid of more than N points, before expanding it (default {DEFAULT_MAX_POINTS})")
    p.add_argument("--quiet", action="store_true", help="print nothing on success (no progress either)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.apps.sweep import run_sweep

    s = run_sweep(args.config, grid=args.grid, overrides=args.overrides, out=args.out, workers=args.workers,
                  scheduler=args.scheduler, rrd=args.rrd, retry_errors=args.retry_errors,
                  max_points=args.max_points, progress=not args.quiet, engine=args.engine, worlds=args.worlds)
    if not args.quiet:
        where = f"{s.backend}, {s.workers} worker(s)" if s.ran else "nothing to run"
        if s.ran and s.engine == "lockstep":
            where += f", lockstep in {s.batches} batch(es)"
        if s.note:
            where += f"; {s.note}"
        print(f"sweep: {s.total} points, {s.ran} run now ({where}), {s.skipped} already done; "
              f"{s.unstable} unstable ({s.oscillating} oscillating, {s.diverged} diverged), "
              f"{s.errors} with errors; {s.wall_s:.1f} s")
        print(f"  wrote {s.out / 'results.csv'}")
    if s.total and s.errors == s.total:
        print(f"teleop-mj: error: sweep: all {s.total} points failed (first error: {s.first_error}); "
              f"see {s.out / 'results.csv'}", file=sys.stderr)
        return 1
    if s.errors:
        print(f"teleop-mj: warning: sweep: {s.errors} of {s.total} points failed (the error column of "
              f"{s.out / 'results.csv'})", file=sys.stderr)
    return 0
