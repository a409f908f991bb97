"""``teleop-mj compare CONFIG... [--set KEY=VALUE ...] [--metrics a,b,...]``: one row per config.

Runs each experiment (no files written) and prints a Markdown table of its metrics, the architecture and
whether it stayed stable: the tables of the README are made with it. A name given with ``--metrics`` that
none of the configs reports is an error (exit 2, naming it and the known ones), found before the long
runs by a probe of each config over a few samples (which metrics a run reports depends only on its
architecture and config, not on its length).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from teleop_mj import config
from teleop_mj.errors import ConfigError

__all__ = ["register", "DEFAULT_METRICS", "table", "known_metrics"]

#: Samples of the probe run that finds the metric names of a config.
PROBE_STEPS = 8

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


def known_metrics(experiments) -> set[str]:
    """The metric names the runs of ``experiments`` report, from a probe of each over a few samples."""
    from teleop_mj.core.loop import simulate

    names: set[str] = set()
    for exp in experiments:
        probe = exp.model_copy(update={"sim": exp.sim.model_copy(update={"duration": PROBE_STEPS * exp.sim.dt})})
        names.update(simulate(probe).metrics)
    return names


def table(paths: list[Path], overrides=(), metrics=DEFAULT_METRICS) -> str:
    """The Markdown table. Raises ConfigError (before the runs) for a name in ``metrics`` that none of the
    configs reports; the default names are shown where some config reports them."""
    from teleop_mj.core.loop import simulate

    experiments = [config.load(path, overrides) for path in paths]
    if tuple(metrics) != DEFAULT_METRICS:
        known = known_metrics(experiments)
        unknown = [m for m in metrics if m not in known]
        if unknown:
            raise ConfigError(f"--metrics: unknown metric {', '.join(map(repr, unknown))} for these configs "
                              f"(known: {', '.join(sorted(known))})")
    rows = []
    for path, exp in zip(paths, experiments):
        result = simulate(exp)
        rows.append((Path(path).stem, result.experiment.architecture.type, result.metrics))
    shown = [m for m in metrics if any(m in r[2] for r in rows)]
    lines = ["| config | architecture | " + " | ".join(shown) + " |", "|---|---|" + "---|" * len(shown)]
    for name, arch, m in rows:
        lines.append(f"| {name} | {arch} | " + " | ".join(_cell(m.get(k)) for k in shown) + " |")
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    metrics = tuple(m.strip() for m in args.metrics.split(",") if m.strip())
    if not metrics:  # ``--metrics ""`` (an unset variable) printed a table with one empty column, exit 0
        raise ConfigError(f"--metrics: no metric name given (got {args.metrics!r}); e.g. --metrics "
                          f"{','.join(DEFAULT_METRICS[:3])}")
    print(table(args.configs, args.overrides, metrics))
    return 0
