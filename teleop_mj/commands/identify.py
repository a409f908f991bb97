"""``teleop-mj identify INPUT``: DC-motor k and tau by LS, RLS and the gradient law (docs/algorithms.md §5.2, seed §4).

Model V = (tau/k) dw/dt + (1/k) w. The regressors come from the §5.1 Kalman estimates of the logged
position, or from a logged velocity when ``--velocity`` is given without ``--position``. The pre-processing
is a preset (:data:`teleop_mj.identification.PRESETS`, docs/algorithms.md §5.2):

* ``--preset consistent`` (the default): RTS smoother with R = the encoder's quantisation variance
  step^2/12, the same zero-phase 5 Hz low-pass on V and on both regressors, V paired as a zero-order hold;
* ``--preset seed``: the seed's Kalman filter q = 1000, R = 1, V unfiltered (reproduces k = 15.68,
  tau = 1.249 on the 500 Hz master log, and is biased, docs/motor_identification.md).

``--estimator``, ``--q``, ``--r``, ``--p0``, ``--cutoff`` (``none``: unfiltered) and ``--voltage-timing``
override single fields of the preset.

Prints a table and writes ``identification.json`` into ``--out DIR`` (default ``runs/<input stem>/``) with
``preset`` and ``preprocessing`` (the fields used, R and the samples trimmed at each end included), for
each of ``ls``, ``rls``, ``adaptive``: ``k``, ``tau``, ``beta``, ``r2`` and ``nrmse`` of V (fit quality)
and ``valid``, plus ``diverged``,
``reason``, ``max_step_gain`` and ``violations`` for ``adaptive``, and ``rls_forgetting``: RLS again with
the forgetting factor ``--forgetting`` (default 0.999). A method is not ``valid`` when k <= 0, tau <= 0,
R^2 < 0.9 (:data:`MIN_R2`), a value is not finite or the gradient law diverged; each such finding is a line
of ``warnings`` and is printed on stderr. A voltage that never changes is an input error (no excitation).

``--plot`` also writes the seed's figures 10-13 as PNGs (:mod:`teleop_mj.estimation_plots`):
``fig10_ls_fit.png`` (V measured vs ls prediction, and w vs the ls model's response to V),
``fig11_rls.png``, ``fig12_adaptive.png`` (with the step gain against the stability bound and the
divergence check) and ``fig13_rls_forgetting.png``: k(t) and tau(t). ``--reference K TAU`` adds dotted
reference lines (e.g. the seed's ``15.226487 1.212946``).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from teleop_mj import identification as idf
from teleop_mj import logs
from teleop_mj.outputs import check_out_dir, default_out, out_dir_arg, staged
from teleop_mj.errors import ConfigError, InputError

__all__ = ["register", "run", "MIN_R2", "fit_warnings"]

#: Below this R^2 of V a fit is flagged (``valid`` false, a warning).
MIN_R2 = 0.9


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
    p.add_argument("--preset", choices=tuple(idf.PRESETS), default=idf.DEFAULT_PRESET,
                   help="pre-processing: consistent (default; RTS, R from the quantisation, 5 Hz on V and "
                        "regressors) or seed (Kalman filter q=1000 R=1, V unfiltered)")
    p.add_argument("--estimator", choices=idf.REGRESSOR_ESTIMATORS, default=None,
                   help="Kalman estimate used for w and dw/dt (default: the preset's, rts or kf)")
    p.add_argument("--q", type=float, default=None, help="Kalman jerk noise intensity (default: the preset's, 1000)")
    p.add_argument("--r", type=float, default=None,
                   help="Kalman measurement noise variance (default: the preset's; consistent: the position's "
                        "quantisation step^2/12; seed: 1)")
    p.add_argument("--p0", type=float, default=None,
                   help="Kalman initial covariance scale (default: the preset's, 0.1)")
    p.add_argument("--cutoff", type=_cutoff, default=None, metavar="HZ|none",
                   help="zero-phase low-pass [Hz] applied to V and the regressors alike, or none "
                        "(default: the preset's; consistent 5, seed none)")
    p.add_argument("--voltage-timing", choices=idf.VOLTAGE_TIMINGS, default=None,
                   help="hold: V(k) held over [t_k, t_k+1), paired as (V(k-1)+V(k))/2; sample: V(k) as is "
                        "(default: the preset's; consistent hold, seed sample)")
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


_NO_CUTOFF = "none"


def _cutoff(text: str) -> float | str:
    """``--cutoff``: a number [Hz] or ``none`` (checked with the other options in :func:`_check_options`)."""
    if text.strip().lower() == _NO_CUTOFF:
        return _NO_CUTOFF
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number [Hz] or none, got {text!r}") from None


def preprocessing(args: argparse.Namespace) -> idf.Preprocessing:
    """The preset of ``--preset`` with the fields given on the command line replaced."""
    base = idf.PRESETS[args.preset]
    changes: dict[str, object] = {}
    for name in ("estimator", "q", "r", "p0"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.cutoff is not None:
        changes["cutoff_hz"] = None if args.cutoff == _NO_CUTOFF else args.cutoff
    if args.voltage_timing is not None:
        changes["voltage_timing"] = args.voltage_timing
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def fit_warnings(name: str, res: idf.IdentificationResult, *, min_r2: float = MIN_R2) -> list[str]:
    """Why the estimate of method ``name`` is not to be trusted (empty: ``valid``).

    Flags k <= 0 or tau <= 0 (not a stable first-order motor with the sign of the data), R^2 of V below
    ``min_r2`` (the model explains V poorly), a value that is not finite, and a diverged gradient law.
    """
    found = []
    if res.diverged:
        found.append(f"{name}: the gradient law diverged ({res.reason})")
    if not (math.isfinite(res.k) and math.isfinite(res.tau)):
        if not res.diverged:
            found.append(f"{name}: k or tau is not finite")
        return found
    if res.k <= 0.0:
        found.append(f"{name}: k = {res.k:.4g} <= 0")
    if res.tau <= 0.0:
        found.append(f"{name}: tau = {res.tau:.4g} s <= 0")
    if not (math.isfinite(res.r2) and res.r2 >= min_r2):
        found.append(f"{name}: R^2 of V = {res.r2:.3f} < {min_r2:g} "
                     "(the first-order model explains the voltage poorly)")
    return found


def _check_options(args: argparse.Namespace) -> None:
    if not (0.0 < args.lam <= 1.0):
        raise ConfigError(f"--lam must be in (0, 1], got {args.lam!r}")
    if not (0.0 < args.forgetting < 1.0):
        raise ConfigError(f"--forgetting must be in (0, 1), got {args.forgetting!r}")
    if args.reference is not None and not all(math.isfinite(v) and v > 0.0 for v in args.reference):
        raise ConfigError(f"--reference K TAU must be finite numbers > 0, got {args.reference!r}")
    for name in ("delta",):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name} must be a finite number > 0, got {v!r}")
    for name in ("gain", "cutoff", "gain_fraction", "q", "r", "p0"):
        v = getattr(args, name)
        if v is not None and v != _NO_CUTOFF and not (math.isfinite(v) and v > 0.0):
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


def _check_signals(source: str, sig: logs.Signals) -> None:
    """Input errors found before any work: no motion, no excitation."""
    moving = sig.position if sig.position is not None else sig.velocity
    if sig.velocity is not None and sig.position is None:
        still = not np.any(moving != 0.0)
    else:
        still = float(np.ptp(moving)) == 0.0
    if still:
        column = sig.names.get("position") or sig.names.get("velocity")
        raise InputError(f"{source}: the motor does not move (column {column!r} is constant): nothing to identify")
    volts = sig.voltage
    if float(np.ptp(volts)) <= 1e-12 * max(1.0, float(np.max(np.abs(volts)))):
        raise InputError(f"{source}: no excitation: column {sig.names['voltage']!r} is constant "
                         f"({float(volts[0]):g} V), so k and tau cannot be told apart")


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    check_out_dir(out)  # before reading the log and identifying
    _check_options(args)
    try:
        pre = preprocessing(args)
    except ValueError as exc:
        raise ConfigError(f"--preset {args.preset}: {exc}") from None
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
    if pre.cutoff_hz is not None and pre.cutoff_hz >= 0.5 / sig.dt:
        raise ConfigError(f"--cutoff {pre.cutoff_hz:g} Hz is not below the Nyquist frequency {0.5 / sig.dt:g} Hz"
                          + ("" if args.cutoff is not None else f" (preset {args.preset}; pass --cutoff)"))
    _check_signals(str(args.input), sig)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # reported below as non-finite regressors
            reg = idf.motor_regressors(t=sig.t, voltage=sig.voltage, position=sig.position,
                                       velocity=sig.velocity, **pre.as_kwargs())
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:  # numerically degenerate input
        raise InputError(f"{args.input}: cannot estimate the regressors ({str(exc).splitlines()[0]})") from None
    if not np.all(np.isfinite(reg.phi)) or not np.all(np.isfinite(reg.y)):
        source = sig.position if sig.position is not None else sig.velocity
        column = sig.names.get("position") or sig.names["velocity"]
        raise InputError(f"{args.input}: the regressors are not finite ({column} values up to "
                         f"{float(np.max(np.abs(source))):.3g} overflow)")
    if np.max(np.abs(reg.phi)) < 1e-12:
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
    warnings: list[str] = []
    report: dict[str, object] = {
        "input": str(args.input),
        "columns": sig.names,
        "samples": int(sig.t.size),
        "dropped_leading_rows": sig.dropped_rows,
        "dt": sig.dt,
        "preset": args.preset,
        "preprocessing": {**dataclasses.asdict(pre), "r": None if not math.isfinite(reg.r) else reg.r,
                          "r_from_quantisation": pre.r is None and sig.position is not None,
                          "trimmed_samples_each_end": reg.trimmed},
        "regressors": reg.description,
        "model": "V = (tau/k) dw/dt + (1/k) w, beta = [tau/k, 1/k]",
        "min_r2": MIN_R2,
    }
    for name, res in results.items():
        found = fit_warnings(name, res)
        warnings += found
        report[name] = {**res.summary(), "valid": not found}
    report["warnings"] = warnings
    report["rls"].update(lam=args.lam, delta=args.delta)  # type: ignore[union-attr]
    report["rls_forgetting"].update(lam=args.forgetting, delta=args.delta)  # type: ignore[union-attr]
    report["adaptive"].update(gain=gain, normalized=args.normalized,  # type: ignore[union-attr]
                              gain_bound=bound)

    with staged(out) as tmp:
        (tmp / "identification.json").write_text(json.dumps(report, indent=2) + "\n")
        pngs = []
        if args.plot:
            pngs = [p.name for p in _write_plots(tmp, args, sig, reg, results, gain=gain, bound=bound)]

    print(f"identify: {sig.t.size} samples, dt={sig.dt:g} s, preset {args.preset}: {reg.description}")
    print(f"  {'method':14s} {'k':>12s} {'tau [s]':>12s} {'R^2':>9s} {'NRMSE':>9s}  note")
    for name, res in results.items():
        note = ("DIVERGED: " + res.reason) if res.diverged else ""
        if name == "adaptive":
            note = f"g={gain:.4g} " + note
        if not report[name]["valid"] and not res.diverged:  # type: ignore[index]
            note = (note + " not valid, see warnings").strip()
        print(f"  {name:14s} {res.k:12.6g} {res.tau:12.6g} {res.r2:9.4f} {res.nrmse:9.4f}  {note}".rstrip())
    print(f"wrote {out}/identification.json" + "".join(f", {p}" for p in pngs))
    for line in warnings:
        print(f"teleop-mj: warning: {line}", file=sys.stderr)
    return 0
