"""``teleop-mj map DIR --x KEY --y KEY [--metric NAME] [--by KEY] [--where KEY=VALUE ...] [--out PNG]``.

Draws a sweep's ``results.csv`` as a stability map over two swept parameters: one panel per value of
``--by`` (default ``architecture.type``), settled points coloured by ``--metric`` (default
``contact_force_rmse``), oscillating ones orange, diverged ones dark. Writes ``DIR/map_<metric>__<x>__<y>.png`` unless ``--out``.
Needs matplotlib (``teleop-mj[plot]``). See docs/sweeps.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]


def _png_arg(text: str) -> Path:
    """argparse ``type`` of map's ``--out``, a PNG file: an empty value is an error (as ``--out`` of the
    commands that write a directory, :func:`teleop_mj.cli.arguments.out_dir_arg`, whose hint names a directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path (an unset shell variable?); give the PNG file to write")
    return Path(text)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="draw a stability / metric map of a sweep over two parameters (PNG)")
    p.add_argument("sweep_dir", type=Path, help="a sweep output directory (holding results.csv)")
    p.add_argument("--x", required=True, metavar="KEY", help="swept key on the horizontal axis")
    p.add_argument("--y", required=True, metavar="KEY", help="swept key on the vertical axis")
    p.add_argument("--metric", default="contact_force_rmse", help="metric coloured in settled cells "
                   "(default contact_force_rmse; 'stable' for the three classes only)")
    p.add_argument("--by", default="architecture.type", metavar="KEY",
                   help="one panel per value of this swept key (default architecture.type)")
    p.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                   help="fix another swept key to one value (repeatable)")
    p.add_argument("--out", type=_png_arg, default=None, help="PNG path (default DIR/map_<metric>__<x>__<y>.png)")
    p.add_argument("--dpi", type=int, default=110)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.config import parse_overrides
    from teleop_mj.errors import ConfigError
    from teleop_mj.io.outputs import check_out_dir
    from teleop_mj.apps.sweep.stability_map import draw_map, map_data

    where = dict(parse_overrides(args.where))
    out = args.out or args.sweep_dir / f"map_{args.metric}__{args.x}__{args.y}.png"
    if args.out is not None:  # the default lies in the sweep's own folder, checked when it is read
        if out.is_dir():
            raise ConfigError(f"--out {out}: is a directory; give the PNG file to write")
        check_out_dir(out.parent)  # before reading the table and drawing
    panels = map_data(args.sweep_dir, x=args.x, y=args.y, metric=args.metric, by=args.by, where=where)
    draw_map(panels, out, x=args.x, y=args.y, metric=args.metric, dpi=args.dpi)
    print(f"wrote {out} ({len(panels)} panel(s))")
    return 0
