"""``teleop-mj zwidth CONFIG [--delay N ...] [--stiffness START:STOP:N] [--damping START:STOP:N]
[--architectures a,b,...] [--set KEY=VALUE] [--workers N] [--engine lockstep|process] --out DIR``.

The Z-width study (:mod:`teleop_mj.apps.zwidth`): a sweep preset over the wall's stiffness and damping, the
architectures and the delays, with the arm of CONFIG holding the master; writes ``DIR/results.csv`` (a
sweep table, resumable) and ``DIR/zwidth_delay<N>.png`` per delay. Bad input: exit 2, one line.
"""
from __future__ import annotations

import argparse

from teleop_mj.cli.arguments import out_dir_arg

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    from teleop_mj.apps.zwidth import DEFAULT_DAMPING, DEFAULT_STIFFNESS

    p = sub.add_parser("zwidth", help="Z-width: the walls (Ke, Be) each architecture renders stably with the arm")
    p.add_argument("config", help="experiment YAML: operator.type arm against an environment.type wall")
    p.add_argument("--delay", type=int, nargs="+", default=None, metavar="N",
                   help="channel delays [samples] (default: the config's channel.delay)")
    p.add_argument("--stiffness", default=DEFAULT_STIFFNESS, metavar="START:STOP:N",
                   help=f"wall stiffness axis [N/m], START:STOP:N or V1,V2,... (default {DEFAULT_STIFFNESS})")
    p.add_argument("--damping", default=DEFAULT_DAMPING, metavar="START:STOP:N",
                   help=f"wall damping axis [N s/m] (default {DEFAULT_DAMPING})")
    p.add_argument("--architectures", default=None, metavar="a,b,...",
                   help="architectures compared (default: the config's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key for every point (repeatable)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: the cores)")
    p.add_argument("--engine", choices=("lockstep", "process"), default="lockstep",
                   help="the sweep engine (default lockstep)")
    p.add_argument("--out", type=out_dir_arg, required=True, help="output directory")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.apps.zwidth import run_zwidth, zwidth_ranges

    archs = [a.strip() for a in args.architectures.split(",")] if args.architectures else None
    z = run_zwidth(args.config, out=args.out, delays=args.delay, stiffness=args.stiffness, damping=args.damping,
                   architectures=archs, overrides=args.overrides, workers=args.workers, engine=args.engine,
                   progress=not args.quiet)
    if not args.quiet:
        s = z.summary
        print(f"zwidth: {s.total} points, {s.ran} run now, {s.skipped} already done; {s.unstable} unstable, "
              f"{s.errors} with errors; {s.wall_s:.1f} s")
        for (arch, delay, be), span in zwidth_ranges(z.out).items():
            text = "none settled" if span is None else f"settled Ke {span[0]:g} .. {span[1]:g} N/m"
            print(f"  {arch}, delay {delay}, Be {be:g} N s/m: {text}")
        print(f"  wrote {z.out / 'results.csv'}")
        for png in z.maps.values():
            print(f"  wrote {png}")
    return 1 if z.summary.total and z.summary.errors == z.summary.total else 0
