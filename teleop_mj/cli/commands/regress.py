"""``teleop-mj regress [--update]``: the regression guard on every shipped config.

Runs each shipped ``configs/*.yaml`` (or the configs named: files or shipped names; no recording) and
compares its guarded metrics with ``tests/regression.json``: contact-force error, position error, and the architecture's own guarded
metrics (channel energy, tank minima, TDPA observer minima and port violation), within ``RTOL``/``ATOL``;
``stable`` and ``contact_samples`` exactly. ``--update`` rewrites the file from the current code: do it on purpose, and say why in the commit.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from teleop_mj import config
from teleop_mj.errors import ConfigError

__all__ = ["register", "GUARDED", "RTOL", "ATOL", "ROOT", "REGRESSION_FILE", "shipped_configs", "measure", "compare"]

ROOT = Path(__file__).resolve().parents[3]  # teleop_mj/cli/commands/regress.py -> the checkout
REGRESSION_FILE = ROOT / "tests" / "regression.json"
#: Metrics compared with tolerance, when the run reports them.
GUARDED = ("contact_force_rmse", "position_rmse", "max_penetration", "min_channel_energy", "min_tank_m",
           "min_tank_s", "min_observer_m", "min_observer_s", "max_port_violation")
EXACT = ("stable", "contact_samples", "steps")
RTOL, ATOL = 1e-4, 1e-9


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("regress", help="check (or --update) the regression file of every shipped config")
    p.add_argument("configs", nargs="*", type=Path,
                   help="config files or shipped config names to check (default: every shipped configs/*.yaml)")
    p.add_argument("--update", action="store_true", help="rewrite tests/regression.json from this code")
    p.add_argument("--file", type=Path, default=None,
                   help="the regression file (default: the checkout's tests/regression.json; a wheel has none)")
    p.set_defaults(func=_main)


def shipped_configs() -> list[Path]:
    """Every shipped ``configs/*.yaml`` (the checkout's or the installed package's)."""
    from teleop_mj.config.shipped import shipped_configs as shipped

    return shipped()


def measure(path: Path) -> dict:
    from teleop_mj.core.loop import simulate

    result = simulate(config.load(path))
    m = result.metrics
    return {k: m[k] for k in GUARDED + EXACT if k in m}


def compare(expected: dict, got: dict) -> list[str]:
    """Differences beyond tolerance, as readable lines (empty: pass)."""
    problems = []
    for key in sorted(set(expected) | set(got)):
        e, g = expected.get(key), got.get(key)
        if key in EXACT or e is None or g is None:
            if e != g:
                problems.append(f"{key}: expected {e}, got {g}")
        elif not math.isclose(e, g, rel_tol=RTOL, abs_tol=ATOL):
            problems.append(f"{key}: expected {e:.9g}, got {g:.9g} (rel {abs(g - e) / max(abs(e), 1e-300):.2e})")
    return problems


def _main(args: argparse.Namespace) -> int:
    import sys

    from teleop_mj.config.shipped import configs_dir, resolve_config

    if args.file is None:
        if not REGRESSION_FILE.is_file():
            raise ConfigError("--file: no regression file here (tests/regression.json comes with the "
                                     "source checkout, not with an installed wheel): pass --file PATH")
        args.file = REGRESSION_FILE
    elif not args.update and not args.file.is_file():
        raise ConfigError(f"--file {args.file}: no such regression file")
    # Every named config is found before the first run: a typo is exit 2, not a failure after minutes.
    paths = [resolve_config(p) for p in args.configs] or shipped_configs()
    if not paths:  # an install without its configs must not pass having checked nothing
        print(f"teleop-mj: error: no configs to check in {configs_dir()}", file=sys.stderr)
        return 1
    stored = json.loads(args.file.read_text()) if args.file.exists() else {}
    failed = 0
    for path in paths:
        got = measure(path)
        name = Path(path).stem
        if args.update:
            stored[name] = got
            print(f"{name}: recorded")
            continue
        if name not in stored:
            print(f"{name}: MISSING from {args.file.name} (run teleop-mj regress --update)")
            failed += 1
            continue
        problems = compare(stored[name], got)
        failed += bool(problems)
        print(f"{name}: {'ok' if not problems else 'CHANGED: ' + '; '.join(problems)}")
    if args.update:
        known = {p.stem for p in shipped_configs()}
        stored = {k: v for k, v in sorted(stored.items()) if k in known}
        args.file.write_text(json.dumps(stored, indent=2, sort_keys=True) + "\n")
        print(f"wrote {args.file}")
        return 0
    return 1 if failed else 0
