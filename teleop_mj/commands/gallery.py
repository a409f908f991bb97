"""``teleop-mj gallery [--out docs/gallery] [--only PATTERN ...] [--set KEY=VALUE ...]``.

Runs every shipped ``configs/figNN_*.yaml`` (in-process, no recording unless ``--runs DIR``), draws each as
the seed report's figure NN into ``DIR/<config stem>.png`` (plus ``figNN_compare.png`` for a figure with
several configs) and writes the index ``DIR/README.md`` (seed figure -> config -> command -> picture); see
:mod:`teleop_mj.gallery`. Exit 0 when every selected config rendered; 2 when one was an invalid config;
1 when one failed otherwise (the others are still rendered and indexed).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gallery", help="render every configs/figNN_*.yaml as the seed's figure NN, with an index")
    p.add_argument("--out", type=Path, default=Path("docs/gallery"), help="gallery directory (default docs/gallery)")
    p.add_argument("--configs", type=Path, default=None,
                   help="where the figNN_*.yaml configs are (default: the project's configs/)")
    p.add_argument("--only", action="append", default=[], metavar="PATTERN",
                   help="render only configs whose name matches (fnmatch, or a substring), repeatable")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key in every config (e.g. sim.duration=2 for a quick look)")
    p.add_argument("--dpi", type=int, default=None, help="resolution [dots per inch] (default 90)")
    p.add_argument("--runs", type=Path, default=None, metavar="DIR",
                   help="also write each run's outputs (trace, metrics, config, recording) to DIR/<name>/")
    p.add_argument("--quiet", action="store_true", help="print only failures")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    try:
        from teleop_mj import gallery, plotting

        plotting._pyplot()
    except ImportError as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return 1
    from teleop_mj.errors import InputError

    if args.dpi is not None and not 10 <= args.dpi <= 600:
        raise InputError(f"--dpi: must be within 10..600 (got {args.dpi})")
    configs = args.configs if args.configs is not None else gallery.ROOT / "configs"
    selected = gallery.discover(configs, only=args.only)
    if not selected:
        what = f" matching {' or '.join(args.only)}" if args.only else ""
        raise InputError(f"{configs}: no figNN_*.yaml configs{what}")

    def progress(entry) -> None:
        if entry.error:
            print(f"teleop-mj: error: {entry.config.name}: {entry.error}", file=sys.stderr)
        elif not args.quiet:
            print(f"  fig {entry.figure:>2}  {entry.config.name:<48} -> {entry.png}")

    t0 = time.perf_counter()
    entries = gallery.render_all(configs, args.out, only=args.only, overrides=tuple(args.overrides),
                                 runs_dir=args.runs, progress=progress,
                                 **({"dpi": args.dpi} if args.dpi else {}))
    index = gallery.write_index(args.out, configs, entries)
    failed = [e for e in entries if e.error]
    if not args.quiet:
        print(f"gallery: {len(entries) - len(failed)}/{len(entries)} config(s) rendered in "
              f"{time.perf_counter() - t0:.1f} s; index {index}")
    if failed:
        return 2 if all(e.user_error for e in failed) else 1
    return 0
