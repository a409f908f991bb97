"""``teleop-mj identify INPUT``: DC-motor k and tau by LS, RLS and the gradient law (notes §5.2, seed §4).

Model V = (tau/k) dw/dt + (1/k) w. The regressors come from the §5.1 Kalman estimates of the logged
position (``--estimator``, default ``kf`` as the seed), or from a logged velocity when ``--velocity`` is
given without ``--position``. ``--cutoff HZ`` low-passes V and the regressors alike (zero phase).

Prints a table and writes ``identification.json`` into ``--out DIR`` (default ``runs/<input stem>/``) with,
for each of ``ls``, ``rls``, ``adaptive``: ``k``, ``tau``, ``beta``, ``r2`` and ``nrmse`` of V (fit quality),
plus ``diverged``, ``reason``, ``max_step_gain`` and ``violations`` for ``adaptive``.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from teleop_mj import identification as idf
from teleop_mj import logs
from teleop_mj.outputs import default_out, staged
from teleop_mj.errors import ConfigError, InputError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "identify",
        help="DC-motor gain k and time constant tau from a voltage/position log (LS, RLS, gradient law)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("input", help="log: .csv (header row), .npz (trace), or whitespace text with a %%-header")
    p.add_argument("--time", help="time column [s] (default: first of t, time, TIME)")
    p.add_argument("--position", help="position column (default: first of position, x_m, M_POS)")
    p.add_argument("--velocity", help="velocity column; used as the source only without --position")
    p.add_argument("--voltage", help="voltage column (default: the position's companion, e.g. M_POS -> M_VOLT)")
    p.add_argument("--estimator", choices=idf.REGRESSOR_ESTIMATORS, default="kf",
                   help="Kalman estimate used for w and dw/dt (default kf, as the seed)")
    p.add_argument("--q", type=float, default=1000.0, help="Kalman jerk noise intensity (default 1000)")
    p.add_argument("--r", type=float, default=1.0, help="Kalman measurement noise variance (default 1)")
    p.add_argument("--p0", type=float, default=0.1, help="Kalman initial covariance scale (default 0.1)")
    p.add_argument("--cutoff", type=float, default=None,
                   help="zero-phase low-pass [Hz] applied to V and the regressors alike (default none)")
    p.add_argument("--lam", type=float, default=1.0, help="RLS forgetting factor, 0 < lam <= 1 (default 1)")
    p.add_argument("--delta", type=float, default=1e3, help="RLS initial covariance P0 = delta I (default 1e3)")
    p.add_argument("--gain", type=float, default=None,
                   help="gradient-law gain g (default: --gain-fraction times the bound 2/(Ts max|phi|^2))")
    p.add_argument("--gain-fraction", type=float, default=1e-3,
                   help="g as a fraction of the stability bound when --gain is not given (default 1e-3: a "
                        "memory of ~10^3 samples; near 1 the law tracks sample-to-sample noise)")
    p.add_argument("--normalized", action="store_true", help="normalised gradient law phi e/(1+|phi|^2)")
    p.add_argument("--keep-leading-zeros", action="store_true", help="do not drop leading all-zero rows")
    p.add_argument("--out", type=Path, help="output directory (default runs/<input stem>/)")
    p.set_defaults(func=run)


def _check_options(args: argparse.Namespace) -> None:
    if not (0.0 < args.lam <= 1.0):
        raise ConfigError(f"--lam must be in (0, 1], got {args.lam!r}")
    for name in ("q", "r", "p0", "delta"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name} must be a finite number > 0, got {v!r}")
    for name in ("gain", "cutoff", "gain_fraction"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name.replace('_', '-')} must be a finite number > 0, got {v!r}")


def run(args: argparse.Namespace) -> int:
    _check_options(args)
    table = logs.read_table(args.input)
    use_velocity = args.velocity is not None and args.position is None
    cols = logs.resolve_columns(table, time=args.time, position=args.position, velocity=args.velocity,
                                voltage=args.voltage, need_position=not use_velocity)
    if cols["voltage"] is None:
        raise InputError(f"{args.input}: no voltage column for position {cols['position']!r}; pass --voltage")
    sig = logs.select_signals(
        table,
        time=cols["time"],
        position=None if use_velocity else cols["position"],
        velocity=cols["velocity"] if use_velocity else None,
        voltage=cols["voltage"],
        drop_leading_zeros=not args.keep_leading_zeros,
    )
    if args.cutoff is not None and args.cutoff >= 0.5 / sig.dt:
        raise ConfigError(f"--cutoff {args.cutoff:g} Hz is not below the Nyquist frequency {0.5 / sig.dt:g} Hz")
    reg = idf.motor_regressors(
        t=sig.t, voltage=sig.voltage, position=sig.position, velocity=sig.velocity,
        estimator=args.estimator, q=args.q, r=args.r, p0=args.p0, cutoff_hz=args.cutoff,
    )
    bound = idf.gradient_gain_bound(reg.phi, dt=reg.dt, normalized=args.normalized)
    gain = args.gain if args.gain is not None else args.gain_fraction * bound
    results = {
        "ls": idf.least_squares(reg.phi, reg.y),
        "rls": idf.recursive_least_squares(reg.phi, reg.y, lam=args.lam, delta=args.delta),
        "adaptive": idf.gradient_adaptive(reg.phi, reg.y, gain=gain, dt=reg.dt, normalized=args.normalized),
    }
    report: dict[str, object] = {
        "input": str(args.input),
        "columns": sig.names,
        "samples": int(sig.t.size),
        "dropped_leading_rows": sig.dropped_rows,
        "dt": sig.dt,
        "regressors": reg.description,
        "model": "V = (tau/k) dw/dt + (1/k) w, beta = [tau/k, 1/k]",
    }
    for name, res in results.items():
        report[name] = res.summary()
    report["rls"].update(lam=args.lam, delta=args.delta)  # type: ignore[union-attr]
    report["adaptive"].update(gain=gain, normalized=args.normalized,  # type: ignore[union-attr]
                              gain_bound=bound)

    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    with staged(out) as tmp:
        (tmp / "identification.json").write_text(json.dumps(report, indent=2) + "\n")

    print(f"identify: {sig.t.size} samples, dt={sig.dt:g} s, {reg.description}")
    print(f"  {'method':10s} {'k':>12s} {'tau [s]':>12s} {'R^2':>9s} {'NRMSE':>9s}  note")
    for name, res in results.items():
        note = ("DIVERGED: " + res.reason) if res.diverged else ""
        if name == "adaptive":
            note = f"g={gain:.4g} " + note
        print(f"  {name:10s} {res.k:12.6g} {res.tau:12.6g} {res.r2:9.4f} {res.nrmse:9.4f}  {note}".rstrip())
    print(f"wrote {out}/identification.json")
    return 0
