"""``teleop-mj estimate INPUT``: every §5.1 estimator over a logged position, compared.

Writes into ``--out DIR`` (default ``runs/<input stem>/``):

* ``estimates.csv``: ``t``, then ``NAME_position, NAME_velocity, NAME_acceleration`` for NAME in
  ``kf, kf_ss, kp, kp_ss, rts, euler_lpf`` (predictors: row k is x(k|k-1); rts: x(k|n)).
* ``estimation.json``: the steady-state gain (and DARE covariance, spectral radius), the settings, and, when
  the input has true velocity/acceleration columns (simulated data), the RMSE of each estimator.
* ``estimation.rrd``: Rerun recording with the seed's comparison plots (Figs. 7-9): filters vs the Euler
  baseline, predictors vs the Euler baseline, filter vs smoother, for velocity and acceleration.
* with ``--plot``: the same comparisons as PNGs (:mod:`teleop_mj.estimation_plots`):
  ``fig07_kalman_filter.png`` (kf, kf_ss, euler_lpf), ``fig08_kalman_predictor.png`` (kp, kp_ss, euler_lpf)
  and ``fig09_kalman_smoother.png`` (kf, rts); velocity and acceleration over the whole log and its start.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from teleop_mj import estimation, logs
from teleop_mj.outputs import check_out_dir, default_out, out_dir_arg, staged
from teleop_mj.errors import ConfigError, InputError

__all__ = ["register", "run", "ESTIMATOR_NAMES", "compute_estimates", "write_rrd", "position_unit",
           "plotting_available"]

#: Column-name prefixes of ``estimates.csv`` (docs/contract.md), in order.
ESTIMATOR_NAMES = ("kf", "kf_ss", "kp", "kp_ss", "rts", "euler_lpf")
_STATES = ("position", "velocity", "acceleration")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="velocity/acceleration from a logged position: KF, predictor, steady state, RTS, Euler+LPF",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("input", help="log: .csv (header row), .npz (trace), or whitespace text with a %%-header")
    p.add_argument("--time", help="time column [s] (default: first of t, time, TIME)")
    p.add_argument("--position", help="position column (default: first of position, x_m, M_POS)")
    p.add_argument("--velocity", help="true velocity column, for RMSE (default: the position's companion)")
    p.add_argument("--acceleration", help="true acceleration column, for RMSE")
    p.add_argument("--q", type=float, default=1000.0, help="jerk noise intensity q (default 1000, seed)")
    p.add_argument("--r", type=float, default=1.0, help="measurement noise variance R (default 1, seed)")
    p.add_argument("--p0", type=float, default=0.1, help="initial covariance scale (default 0.1, seed)")
    p.add_argument("--cutoff", type=float, default=5.0, help="Euler baseline low-pass cutoff [Hz] (default 5)")
    p.add_argument("--keep-leading-zeros", action="store_true", help="do not drop leading all-zero rows")
    p.add_argument("--out", type=out_dir_arg, help="output directory (default runs/<input stem>/)")
    p.add_argument("--plot", action="store_true",
                   help="also write fig07_kalman_filter.png, fig08_kalman_predictor.png, fig09_kalman_smoother.png")
    p.add_argument("--unit", choices=("rad", "m"), default=None,
                   help="position unit for the --plot axes (default m for x_m/x_s columns, else rad)")
    p.set_defaults(func=run)


def compute_estimates(y: np.ndarray, model: estimation.ConstantAccelerationModel, *, cutoff_hz: float) -> dict[str, np.ndarray]:
    """Every estimator over positions y (n,): name -> (n, 3) [position, velocity, acceleration]."""
    fp = estimation.filter_pass(y, model)
    return {
        "kf": fp.x_post,
        "kf_ss": estimation.steady_state_filter(y, model),
        "kp": estimation.kalman_predictor(y, model),
        "kp_ss": estimation.steady_state_predictor(y, model),
        "rts": estimation.rts_smooth_pass(fp, model)[0],
        "euler_lpf": estimation.euler_lpf(y, dt=model.dt, cutoff_hz=cutoff_hz),
    }


def _model(args: argparse.Namespace, dt: float) -> estimation.ConstantAccelerationModel:
    for name in ("q", "r", "p0", "cutoff"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"--{name} must be a finite number > 0, got {v!r}")
    if args.cutoff >= 0.5 / dt:
        raise ConfigError(f"--cutoff {args.cutoff:g} Hz is not below the Nyquist frequency {0.5 / dt:g} Hz")
    return estimation.ConstantAccelerationModel(dt=dt, q=args.q, r=args.r, p0=args.p0)


def write_rrd(path: Path, t: np.ndarray, est: dict[str, np.ndarray], signals: logs.Signals, *,
              name: str = "estimate", config: dict | None = None, metrics: dict | None = None) -> None:
    """Save the seed's comparison plots (Figs. 7-9) as a Rerun recording at ``path``.

    The log's time [s] is on the project's one timeline (:data:`teleop_mj.recording.TIMELINE`); ``name``,
    ``config`` and ``metrics`` (scalars) become the recording's properties
    (:func:`teleop_mj.recording.send_properties`).
    """
    import rerun as rr
    import rerun.blueprint as rrb

    from teleop_mj.recording import TIMELINE, new_stream, send_properties

    rec = new_stream(name)
    rec.set_sinks(rr.FileSink(str(path)))
    send_properties(rec, name=name, command="estimate", config=config, metrics=metrics)
    colors = {"kf": (31, 119, 180), "kf_ss": (255, 127, 14), "kp": (44, 160, 44), "kp_ss": (214, 39, 40),
              "rts": (148, 103, 189), "euler_lpf": (127, 127, 127), "truth": (0, 0, 0), "measured": (0, 0, 0)}
    times = rr.TimeColumn(TIMELINE, duration=t)
    series: dict[str, np.ndarray] = {}
    for i, state in enumerate(_STATES):
        for name, x in est.items():
            series[f"{state}/{name}"] = x[:, i]
    series["position/measured"] = signals.position
    for state in ("velocity", "acceleration"):
        truth = getattr(signals, state)
        if truth is not None:
            series[f"{state}/truth"] = truth
    for entity, values in series.items():
        name = entity.split("/")[1]
        rec.log(entity, rr.SeriesLines(names=name, colors=[colors[name]]), static=True)
        rec.send_columns(entity, indexes=[times], columns=rr.Scalars.columns(scalars=values))

    def view(state: str, names: tuple[str, ...], title: str) -> rrb.TimeSeriesView:
        contents = [f"/{state}/{n}" for n in (*names, "truth") if f"{state}/{n}" in series]
        return rrb.TimeSeriesView(origin=f"/{state}", contents=contents, name=title)

    tabs = []
    for label, names in (("Filter (Fig. 7)", ("kf", "kf_ss", "euler_lpf")),
                         ("Predictor (Fig. 8)", ("kp", "kp_ss", "euler_lpf")),
                         ("Smoother (Fig. 9)", ("kf", "rts"))):
        tabs.append(rrb.Vertical(view("velocity", names, f"velocity: {label}"),
                                 view("acceleration", names, f"acceleration: {label}"), name=label))
    tabs.append(rrb.TimeSeriesView(origin="/position", name="position"))
    rec.send_blueprint(rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True))
    rec.flush()
    rec.disconnect()


def position_unit(column: str, unit: str | None = None) -> str:
    """The position unit of a column for plot labels: ``unit`` if given, m for ``x_m``/``x_s``, else rad."""
    if unit is not None:
        return unit
    return "m" if column in ("x_m", "x_s") else "rad"


def _write_plots(tmp: Path, args: argparse.Namespace, sig: logs.Signals, est: dict[str, np.ndarray],
                 model: estimation.ConstantAccelerationModel) -> list[Path]:
    from teleop_mj import estimation_plots

    subtitle = (f"{Path(args.input).name}, column {sig.names['position']}: {sig.t.size} samples, "
                f"Ts = {sig.dt:g} s; q = {model.q:g}, R = {model.r:g}, P0 = {model.p0:g} I; "
                f"euler_lpf cutoff {args.cutoff:g} Hz")
    return estimation_plots.write_estimation_figures(
        tmp, sig.t, est, velocity=sig.velocity, acceleration=sig.acceleration,
        unit=position_unit(sig.names["position"], getattr(args, "unit", None)), subtitle=subtitle)


def plotting_available() -> bool:
    """True when matplotlib is importable; else print the error (for ``--plot``) and return False."""
    import sys

    from teleop_mj import plotting

    try:
        plotting._pyplot()
    except ImportError as exc:
        print(f"teleop-mj: error: --plot: {exc}", file=sys.stderr)
        return False
    return True


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    check_out_dir(out)  # before reading and filtering the log
    if getattr(args, "plot", False) and not plotting_available():
        return 1
    table = logs.read_table(args.input)
    cols = logs.resolve_columns(table, time=args.time, position=args.position, velocity=args.velocity,
                                acceleration=args.acceleration)
    sig = logs.select_signals(table, time=cols["time"], position=cols["position"], velocity=cols["velocity"],
                              acceleration=cols["acceleration"], drop_leading_zeros=not args.keep_leading_zeros)
    model = _model(args, sig.dt)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # reported below as non-finite estimates
            est = compute_estimates(sig.position, model, cutoff_hz=args.cutoff)
            ss = estimation.steady_state_gain(model)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:  # numerically degenerate input
        raise InputError(f"{args.input}: cannot estimate ({str(exc).splitlines()[0]})") from None
    bad = [name for name, x in est.items() if not np.all(np.isfinite(x))]
    if bad:
        raise InputError(f"{args.input}: the {', '.join(bad)} estimates are not finite (position values up to "
                         f"{float(np.max(np.abs(sig.position))):.3g} overflow)")

    header = ["t"] + [f"{n}_{s}" for n in ESTIMATOR_NAMES for s in _STATES]
    table_out = np.column_stack([sig.t] + [est[n] for n in ESTIMATOR_NAMES])
    report: dict[str, object] = {
        "input": str(args.input),
        "columns": sig.names,
        "samples": int(sig.t.size),
        "dropped_leading_rows": sig.dropped_rows,
        "dt": sig.dt,
        "model": {"q": model.q, "r": model.r, "p0": model.p0, "x0": "[y0, 0, 0]"},
        "euler_lpf_cutoff_hz": args.cutoff,
        "steady_state": {
            "gain": ss.gain.tolist(),
            "predictor_gain": ss.predictor_gain.tolist(),
            "P_prior": ss.P_prior.tolist(),
            "spectral_radius": ss.spectral_radius,
        },
        "rows": {"kf": "x(k|k)", "kf_ss": "x(k|k)", "kp": "x(k|k-1)", "kp_ss": "x(k|k-1)", "rts": "x(k|n)",
                 "euler_lpf": "backward difference + first-order low-pass"},
    }
    rmse: dict[str, dict[str, float]] = {}
    for i, state in enumerate(_STATES):
        truth = getattr(sig, state) if state != "position" else None
        if truth is None:
            continue
        for name in ESTIMATOR_NAMES:
            rmse.setdefault(name, {})[state] = float(np.sqrt(np.mean((est[name][:, i] - truth) ** 2)))
    if rmse:
        report["rmse"] = rmse

    with staged(out) as tmp:
        np.savetxt(tmp / "estimates.csv", table_out, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
        (tmp / "estimation.json").write_text(json.dumps(report, indent=2) + "\n")
        props = {"input": str(args.input), "position": sig.names["position"], "samples": int(sig.t.size),
                 "dt": sig.dt, "q": model.q, "r": model.r, "p0": model.p0, "cutoff_hz": args.cutoff}
        scores = {"spectral_radius": ss.spectral_radius,
                  **{f"{n}_{s}_rmse": v for n, by in rmse.items() for s, v in by.items()}}
        write_rrd(tmp / "estimation.rrd", sig.t, est, sig, name=f"estimate {Path(args.input).stem}",
                  config=props, metrics=scores)
        pngs = []
        if getattr(args, "plot", False):
            pngs = [p.name for p in _write_plots(tmp, args, sig, est, model)]
    k = ss.gain
    print(f"estimate: {sig.t.size} samples, dt={sig.dt:g} s; K_inf=[{k[0]:.6g}, {k[1]:.6g}, {k[2]:.6g}]; "
          f"wrote {out}/estimates.csv, estimation.json, estimation.rrd" + "".join(f", {p}" for p in pngs))
    if rmse:
        for name in ESTIMATOR_NAMES:
            print(f"  {name:10s} " + "  ".join(f"{s}_rmse={v:.4g}" for s, v in rmse[name].items()))
    return 0
