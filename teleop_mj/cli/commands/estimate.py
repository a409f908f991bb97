"""``teleop-mj estimate INPUT``: every §5.1 estimator over a logged position, compared.

Writes into ``--out DIR`` (default ``runs/<input stem>/``):

* ``estimates.csv``: ``t``, then ``NAME_position, NAME_velocity, NAME_acceleration`` for NAME in
  ``kf, kf_ss, kp, kp_ss, rts, euler_lpf`` (predictors: row k is x(k|k-1); rts: x(k|n)).
* ``estimation.json``: the steady-state gain (and DARE covariance, spectral radius), the settings, and, when
  the input has true velocity/acceleration columns (simulated data), the RMSE of each estimator.
* ``estimation.rrd``: Rerun recording with the seed's comparison plots (Figs. 7-9): filters vs the Euler
  baseline, predictors vs the Euler baseline, filter vs smoother, for velocity and acceleration.
* with ``--plot``: the same comparisons as PNGs (:mod:`teleop_mj.output.estimation_plots`):
  ``fig07_kalman_filter.png`` (kf, kf_ss, euler_lpf), ``fig08_kalman_predictor.png`` (kp, kp_ss, euler_lpf)
  and ``fig09_kalman_smoother.png`` (kf, rts); velocity and acceleration over the whole log and its start.

The work is :func:`teleop_mj.apps.motor_estimate.estimate` (the gallery calls it too); this module parses the
options and prints the summary.
"""
from __future__ import annotations

import argparse
import dataclasses

from teleop_mj.apps.motor_estimate import (  # noqa: F401  (re-exported: the names estimate has always had)
    ESTIMATOR_NAMES, EstimateOptions, compute_estimates, estimate, position_unit, write_rrd)
from teleop_mj.cli.arguments import out_dir_arg

__all__ = ["register", "run", "ESTIMATOR_NAMES", "compute_estimates", "write_rrd", "position_unit"]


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


def run(args: argparse.Namespace) -> int:
    opts = EstimateOptions(**{f.name: getattr(args, f.name) for f in dataclasses.fields(EstimateOptions)})
    res = estimate(opts)  # no matplotlib with --plot: PlottingUnavailable, exit 1 (teleop_mj.cli)
    k = res.gain
    print(f"estimate: {res.samples} samples, dt={res.dt:g} s; K_inf=[{k[0]:.6g}, {k[1]:.6g}, {k[2]:.6g}]; "
          f"wrote {res.out}/estimates.csv, estimation.json, estimation.rrd" + "".join(f", {p}" for p in res.pngs))
    if res.rmse:
        for name in ESTIMATOR_NAMES:
            print(f"  {name:10s} " + "  ".join(f"{s}_rmse={v:.4g}" for s, v in res.rmse[name].items()))
    return 0
