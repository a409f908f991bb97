"""``teleop-mj identify INPUT``: DC-motor k and tau by LS, RLS and the gradient law (notes §5.2, seed §4).

Model V = (tau/k) dw/dt + (1/k) w. The regressors come from the §5.1 Kalman estimates of the logged
position (``--estimator``, default ``kf`` as the seed), or from a logged velocity when ``--velocity`` is
given without ``--position``. ``--cutoff HZ`` low-passes V and the regressors alike (zero phase).

Prints a table and writes ``identification.json`` into ``--out DIR`` (default ``runs/<input stem>/``) with,
for each of ``ls``, ``rls``, ``adaptive``: ``k``, ``tau``, ``beta``, ``r2`` and ``nrmse`` of V (fit quality),
plus ``diverged``, ``reason``, ``max_step_gain`` and ``violations`` for ``adaptive``, and ``rls_forgetting``:
RLS again with the forgetting factor ``--forgetting`` (default 0.999).

``--plot`` also writes the seed's figures 10-13 as PNGs (:mod:`teleop_mj.estimation_plots`):
``fig10_ls_fit.png`` (V measured vs ls prediction, and w vs the ls model's response to V),
``fig11_rls.png``, ``fig12_adaptive.png`` (with the step gain against the stability bound and the
divergence check) and ``fig13_rls_forgetting.png``: k(t) and tau(t). ``--reference K TAU`` adds dotted
reference lines (e.g. the seed's ``15.226487 1.212946``).
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from teleop_mj import identification as idf
from teleop_mj import logs
from teleop_mj.outputs import check_out_dir, default_out, out_dir_arg, staged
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
    p.add_argument("--forgetting", type=float, default=0.999,
                   help="forgetting factor of the extra RLS run rls_forgetting, 0 < lam < 1 (default 0.999)")
    p.add_argument("--keep-leading-zeros", action="store_true", help="do not drop leading all-zero rows")
    p.add_argument("--out", type=out_dir_arg, help="output directory (default runs/<input stem>/)")
    p.add_argument("--plot", action="store_true",
                   help="also write fig10_ls_fit.png, fig11_rls.png, fig12_adaptive.png, fig13_rls_forgetting.png")
    p.add_argument("--reference", type=float, nargs=2, metavar=("K", "TAU"), default=None,
                   help="k and tau drawn as dotted reference lines in the --plot figures")
    p.add_argument("--reference-name", default="reference", help="legend label of --reference (default reference)")
    p.set_defaults(func=run)


def _check_options(args: argparse.Namespace) -> None:
    if not (0.0 < args.lam <= 1.0):
        raise ConfigError(f"--lam must be in (0, 1], got {args.lam!r}")
    if not (0.0 < args.forgetting < 1.0):
        raise ConfigError(f"--forgetting must be in (0, 1), got {args.forgetting!r}")
    if args.reference is not None and not all(math.isfinite(v) and v > 0.0 for v in args.reference):
        raise ConfigError(f"--reference K TAU must be finite numbers > 0, got {args.reference!r}")
    for name in ("q", "r", "p0", "delta"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name} must be a finite number > 0, got {v!r}")
    for name in ("gain", "cutoff", "gain_fraction"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name.replace('_', '-')} must be a finite number > 0, got {v!r}")


def _write_plots(tmp: Path, args: argparse.Namespace, sig: logs.Signals, reg: idf.Regressors,
                 results: dict[str, idf.IdentificationResult], *, gain: float, bound: float) -> list[Path]:
    from teleop_mj import estimation_plots
    from teleop_mj.commands.estimate import position_unit

    source = sig.names.get("position") or sig.names.get("velocity")
    unit = position_unit(source or "")
    subtitle = (f"{Path(args.input).name}, {source} and {sig.names['voltage']}: {sig.t.size} samples, "
                f"Ts = {sig.dt:g} s; {reg.description}")
    reference = None if args.reference is None else (args.reference_name, *args.reference)
    return estimation_plots.write_identification_figures(
        tmp, reg, results, gain=gain, bound=bound, lam=args.lam, forgetting_lam=args.forgetting,
        normalized=args.normalized, reference=reference, velocity_unit=f"{unit}/s", subtitle=subtitle)


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    check_out_dir(out)  # before reading the log and identifying
    _check_options(args)
    if args.plot:
        from teleop_mj.commands.estimate import plotting_available

        if not plotting_available():
            return 1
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
    if not np.all(np.isfinite(reg.phi)) or np.max(np.abs(reg.phi)) < 1e-12:
        raise InputError(f"{args.input}: the motor does not move (velocity and acceleration regressors are all "
                         "zero): nothing to identify")
    bound = idf.gradient_gain_bound(reg.phi, dt=reg.dt, normalized=args.normalized)
    gain = args.gain if args.gain is not None else args.gain_fraction * bound
    results = {
        "ls": idf.least_squares(reg.phi, reg.y),
        "rls": idf.recursive_least_squares(reg.phi, reg.y, lam=args.lam, delta=args.delta),
        "adaptive": idf.gradient_adaptive(reg.phi, reg.y, gain=gain, dt=reg.dt, normalized=args.normalized),
        "rls_forgetting": idf.recursive_least_squares(reg.phi, reg.y, lam=args.forgetting, delta=args.delta),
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
    report["rls_forgetting"].update(lam=args.forgetting, delta=args.delta)  # type: ignore[union-attr]
    report["adaptive"].update(gain=gain, normalized=args.normalized,  # type: ignore[union-attr]
                              gain_bound=bound)

    with staged(out) as tmp:
        (tmp / "identification.json").write_text(json.dumps(report, indent=2) + "\n")
        pngs = []
        if args.plot:
            pngs = [p.name for p in _write_plots(tmp, args, sig, reg, results, gain=gain, bound=bound)]

    print(f"identify: {sig.t.size} samples, dt={sig.dt:g} s, {reg.description}")
    print(f"  {'method':14s} {'k':>12s} {'tau [s]':>12s} {'R^2':>9s} {'NRMSE':>9s}  note")
    for name, res in results.items():
        note = ("DIVERGED: " + res.reason) if res.diverged else ""
        if name == "adaptive":
            note = f"g={gain:.4g} " + note
        print(f"  {name:14s} {res.k:12.6g} {res.tau:12.6g} {res.r2:9.4f} {res.nrmse:9.4f}  {note}".rstrip())
    print(f"wrote {out}/identification.json" + "".join(f", {p}" for p in pngs))
    return 0
