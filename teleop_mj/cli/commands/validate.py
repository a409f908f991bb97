"""``teleop-mj validate CONFIG [--set ...]``: exit 0 if the config is valid, 2 with the offending key if not.

A valid config also prints the run's memory and work estimate (:mod:`teleop_mj.core.resources`); a config
whose estimate exceeds ``sim.max_memory_mb`` is invalid (``run`` would refuse it).
"""
from __future__ import annotations

import argparse

from teleop_mj import config
from teleop_mj.core import resources

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check an experiment config (exit 0 valid, 2 invalid)")
    p.add_argument("config", help="experiment YAML file, or the name of a shipped config")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--print", dest="show", action="store_true", help="print the resolved config")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    exp = config.load(args.config, args.overrides)
    est = resources.check(exp)
    if args.show:
        print(config.to_yaml(exp), end="")
    else:
        print(f"{args.config}: ok ({exp.architecture.type}, {exp.sim.steps} steps; {est.summary()})")
    return 0
