"""The §5.1 estimators over a logged position, compared and written: what ``teleop-mj estimate`` does
(docs/algorithms.md §5.1, seed Figs. 7-9), as a library function (:func:`estimate`) the command
(:mod:`teleop_mj.cli.commands.estimate`) and the gallery (:mod:`teleop_mj.apps.gallery`) both call.

Writes into ``out`` (default ``runs/<input stem>/``), all or nothing:

* ``estimates.csv``: ``t``, then ``NAME_position, NAME_velocity, NAME_acceleration`` for NAME in
  :data:`ESTIMATOR_NAMES` (predictors: row k is x(k|k-1); rts: x(k|n)).
* ``estimation.json``: the steady-state gain (and DARE covariance, spectral radius), the settings, and, when
  the input has true velocity/acceleration columns (simulated data), the RMSE of each estimator.
* ``estimation.rrd``: Rerun recording with the seed's comparison plots (Figs. 7-9).
* with ``plot``: ``fig07_kalman_filter.png``, ``fig08_kalman_predictor.png``, ``fig09_kalman_smoother.png``
  (:mod:`teleop_mj.output.estimation_plots`).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj.estimation import estimators as estimation
from teleop_mj.io import logs
from teleop_mj.errors import ConfigError, InputError, PlottingUnavailable
from teleop_mj.io.outputs import check_out_dir, default_out, staged

__all__ = ["ESTIMATOR_NAMES", "EstimateOptions", "EstimateRun", "PlottingUnavailable", "compute_estimates",
           "estimate", "position_unit", "require_plotting", "write_rrd"]

#: Column-name prefixes of ``estimates.csv`` (docs/contract.md), in order.
ESTIMATOR_NAMES = ("kf", "kf_ss", "kp", "kp_ss", "rts", "euler_lpf")
_STATES = ("position", "velocity", "acceleration")


@dataclass(frozen=True)
class EstimateOptions:
    """The settings of one estimation (the ``teleop-mj estimate`` options, same names and defaults).

    Attributes:
        input: the log (.csv, .npz or whitespace text). out: output directory (None: ``runs/<input stem>/``).
        time, position, velocity, acceleration: column names (None: the defaults of
            :func:`teleop_mj.io.logs.resolve_columns`). q: jerk noise intensity. r: measurement noise variance R.
        p0: initial covariance scale. cutoff: Euler baseline low-pass cutoff [Hz].
        keep_leading_zeros: keep leading all-zero rows. plot: also draw Figs. 7-9 as PNGs.
        unit: position unit of the plot axes (None: :func:`position_unit`).
    """

    input: str | Path
    out: Path | None = None
    time: str | None = None
    position: str | None = None
    velocity: str | None = None
    acceleration: str | None = None
    q: float = 1000.0
    r: float = 1.0
    p0: float = 0.1
    cutoff: float = 5.0
    keep_leading_zeros: bool = False
    plot: bool = False
    unit: str | None = None


@dataclass(frozen=True)
class EstimateRun:
    """What :func:`estimate` wrote: ``out`` (the directory), ``report`` (``estimation.json``), ``pngs``
    (picture file names), ``samples``, ``dt`` [s], ``gain`` (steady-state K_inf, (3,)) and ``rmse``
    (estimator -> state -> RMSE, empty without true columns)."""

    out: Path
    report: dict
    pngs: list[str]
    samples: int
    dt: float
    gain: np.ndarray
    rmse: dict[str, dict[str, float]]


def require_plotting() -> None:
    """Raise :class:`~teleop_mj.errors.PlottingUnavailable` (``--plot: ...``) when matplotlib is not
    importable."""
    from teleop_mj.output import plotting

    plotting.require("--plot")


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


def _model(args: EstimateOptions, dt: float) -> estimation.ConstantAccelerationModel:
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

    The log's time [s] is on the project's one timeline (:data:`teleop_mj.output.recording.TIMELINE`); ``name``,
    ``config`` and ``metrics`` (scalars) become the recording's properties
    (:func:`teleop_mj.output.recording.send_properties`).
    """
    import rerun as rr
    import rerun.blueprint as rrb

    from teleop_mj.output.recording import TIMELINE, new_stream, send_properties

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


def _write_plots(tmp: Path, args: EstimateOptions, sig: logs.Signals, est: dict[str, np.ndarray],
                 model: estimation.ConstantAccelerationModel) -> list[Path]:
    from teleop_mj.output import estimation_plots

    subtitle = (f"{Path(args.input).name}, column {sig.names['position']}: {sig.t.size} samples, "
                f"Ts = {sig.dt:g} s; q = {model.q:g}, R = {model.r:g}, P0 = {model.p0:g} I; "
                f"euler_lpf cutoff {args.cutoff:g} Hz")
    return estimation_plots.write_estimation_figures(
        tmp, sig.t, est, velocity=sig.velocity, acceleration=sig.acceleration,
        unit=position_unit(sig.names["position"], args.unit), subtitle=subtitle)


def estimate(args: EstimateOptions) -> EstimateRun:
    """Run every estimator over ``args.input`` and write the outputs into ``args.out`` (module docstring).

    Checked before any work: ``out`` (:func:`teleop_mj.io.outputs.check_out_dir`), then matplotlib when
    ``plot`` (:class:`PlottingUnavailable`), then the log and the options.

    Raises:
        ConfigError: an unusable ``out``, or q, R, P0, cutoff not finite and > 0, or a cutoff at or above
            the log's Nyquist frequency.
        InputError: an unreadable log, or estimates that are not finite.
    """
    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    check_out_dir(out)  # before reading and filtering the log
    if args.plot:
        require_plotting()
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
        if args.plot:
            pngs = [p.name for p in _write_plots(tmp, args, sig, est, model)]
    return EstimateRun(out=out, report=report, pngs=pngs, samples=int(sig.t.size), dt=sig.dt, gain=ss.gain,
                       rmse=rmse)
