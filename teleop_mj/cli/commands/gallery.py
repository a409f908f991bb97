"""``teleop-mj gallery [--out docs/gallery] [--only PATTERN ...] [--set KEY=VALUE ...]``.

Runs every shipped ``configs/figNN_*.yaml`` (in-process, no recording unless ``--runs DIR``), draws each as
the seed report's figure NN into ``DIR/<config stem>.png`` (plus ``figNN_compare.png`` for a figure with
several configs) and writes the index ``DIR/README.md`` (seed figure -> config -> command -> picture); see
:mod:`teleop_mj.apps.gallery`. Seed figures 7-13 are drawn from a motor log by ``teleop-mj estimate/identify
--plot`` (``--motor-log PATH``; default the shared 500 Hz log beside the repository, else simulated
DC-motor data; ``sim`` forces the simulation, ``none`` skips them). Exit 0 when every selected figure
rendered; 2 when one was an invalid config or input; 1 when one failed otherwise (the others are still
rendered and indexed).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from teleop_mj.io.outputs import check_out_dir
from teleop_mj.cli.arguments import out_dir_arg

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gallery", help="render every configs/figNN_*.yaml as the seed's figure NN, with an index")
    p.add_argument("--out", type=out_dir_arg, default=Path("docs/gallery"), help="gallery directory (default docs/gallery)")
    p.add_argument("--configs", type=Path, default=None,
                   help="where the figNN_*.yaml configs are (default: the shipped configs/)")
    p.add_argument("--only", action="append", default=[], metavar="PATTERN",
                   help="render only configs whose name matches (fnmatch, or a substring), repeatable")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key in every config (e.g. sim.duration=2 for a quick look)")
    p.add_argument("--dpi", type=int, default=None, help="resolution [dots per inch] (default 90)")
    p.add_argument("--runs", type=out_dir_arg, default=None, metavar="DIR",
                   help="also write each run's outputs (trace, metrics, config, recording) to DIR/<name>/")
    p.add_argument("--motor-log", default=None, metavar="PATH|sim|none",
                   help="log of seed figures 7-13 (default: ../shared/data/motor_logs/master_slave_500Hz.txt "
                        "beside the repository if present, else simulated DC-motor data; 'sim' forces the "
                        "simulation, 'none' skips these figures)")
    p.add_argument("--quiet", action="store_true", help="print only failures")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.apps import gallery
    from teleop_mj.output import plotting

    plotting.require()
    from teleop_mj.errors import InputError

    if args.dpi is not None and not 10 <= args.dpi <= 600:
        raise InputError(f"--dpi: must be within 10..600 (got {args.dpi})")
    from teleop_mj.config.shipped import configs_dir

    check_out_dir(args.out)  # before rendering anything
    if args.runs is not None:
        check_out_dir(args.runs, option="--runs")
    configs = args.configs if args.configs is not None else configs_dir()
    selected = gallery.discover(configs, only=args.only)
    with_motor = args.motor_log != "none" and bool(gallery.motor_stems(args.only))
    if not selected and not with_motor:
        what = f" matching {' or '.join(args.only)}" if args.only else ""
        raise InputError(f"{configs}: no figNN_*.yaml configs{what}")

    def progress(entry) -> None:
        name = entry.stem if isinstance(entry, gallery.MotorEntry) else entry.config.name
        if entry.error:
            print(f"teleop-mj: error: {name}: {entry.error}", file=sys.stderr)
        elif not args.quiet:
            print(f"  fig {entry.figure:>2}  {name:<48} -> {entry.png}")

    t0 = time.perf_counter()
    entries = []
    if selected:
        entries = gallery.render_all(configs, args.out, only=args.only, overrides=tuple(args.overrides),
                                     runs_dir=args.runs, progress=progress,
                                     **({"dpi": args.dpi} if args.dpi else {}))
    if with_motor:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="teleop_mj_gallery_") as tmp:
            source = gallery.motor_source(args.motor_log, args.runs if args.runs is not None else tmp)
            if not args.quiet:
                print(f"  figures 7-13 from {source.label}")
            entries += gallery.render_motor_figures(args.out, source, only=args.only, runs_dir=args.runs,
                                                    progress=progress)
    index = gallery.write_index(args.out, configs, entries)
    failed = [e for e in entries if e.error]
    if not args.quiet:
        print(f"gallery: {len(entries) - len(failed)}/{len(entries)} figure(s) rendered in "
              f"{time.perf_counter() - t0:.1f} s; index {index}")
    if failed:
        return 2 if all(e.user_error for e in failed) else 1
    return 0
