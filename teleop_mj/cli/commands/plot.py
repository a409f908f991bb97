"""``teleop-mj plot RUN_DIR [--out DIR] [--dpi N]``: PNG figures of a finished run.

Reads ``trace.npz`` (required), ``config.yaml`` and ``metrics.json`` (optional) from RUN_DIR and writes
``figure.png`` (every panel, in the seed report's layout) and one ``<panel>.png`` per panel into DIR
(default RUN_DIR); see :mod:`teleop_mj.output.plotting`. Exit 2 if RUN_DIR has no readable trace.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from teleop_mj.io.outputs import check_out_dir
from teleop_mj.cli.arguments import out_dir_arg

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="PNG figures of a run directory (positions, velocities, forces, ...)")
    p.add_argument("run_dir", type=Path, help="a directory written by teleop-mj run (holds trace.npz)")
    p.add_argument("--out", type=out_dir_arg, default=None, help="where to write the PNGs (default RUN_DIR)")
    p.add_argument("--dpi", type=int, default=None, help="resolution [dots per inch] (default 90)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.output import plotting

    plotting.require()
    if args.dpi is not None and not 10 <= args.dpi <= 600:
        from teleop_mj.errors import InputError

        raise InputError(f"--dpi: must be within 10..600 (got {args.dpi})")
    check_out_dir(args.out if args.out is not None else args.run_dir)  # before drawing
    paths = plotting.plot_run(args.run_dir, args.out, **({"dpi": args.dpi} if args.dpi else {}))
    if not args.quiet:
        print(f"wrote {len(paths)} figure(s) to {paths[0].parent}/: " + ", ".join(p.name for p in paths))
    return 0
