"""``teleop-mj compare CONFIG... [--set KEY=VALUE ...] [--metrics a,b,...]``: one row per config.

Runs each experiment (no files written) and prints a Markdown table of its metrics, the architecture and
whether it stayed stable: the tables of the README are made with it.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from teleop_mj import config

__all__ = ["register", "DEFAULT_METRICS", "table"]

DEFAULT_METRICS = ("stable", "contact_force_rmse", "position_rmse", "max_penetration", "min_channel_energy",
                   "min_tank_m", "min_tank_s", "max_port_violation")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="run several configs and print a Markdown table of their metrics")
    p.add_argument("configs", nargs="+", type=Path)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override applied to every config")
    p.add_argument("--metrics", default=",".join(DEFAULT_METRICS), help="comma-separated metric names")
    p.set_defaults(func=_main)


def _cell(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "**no**"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def table(paths: list[Path], overrides=(), metrics=DEFAULT_METRICS) -> str:
    from teleop_mj.sim import simulate

    rows = []
    for path in paths:
        result = simulate(config.load(path, overrides))
        rows.append((Path(path).stem, result.experiment.architecture.type, result.metrics))
    shown = [m for m in metrics if any(m in r[2] for r in rows)]
    lines = ["| config | architecture | " + " | ".join(shown) + " |", "|---|---|" + "---|" * len(shown)]
    for name, arch, m in rows:
        lines.append(f"| {name} | {arch} | " + " | ".join(_cell(m.get(k)) for k in shown) + " |")
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    metrics = tuple(m.strip() for m in args.metrics.split(",") if m.strip())
    print(table(args.configs, args.overrides, metrics))
    return 0
