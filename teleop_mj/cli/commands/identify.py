"""``teleop-mj identify INPUT``: DC-motor k and tau by LS, RLS and the gradient law (docs/algorithms.md §5.2, seed §4).

Model V = (tau/k) dw/dt + (1/k) w. The regressors come from the §5.1 Kalman estimates of the logged
position, or from a logged velocity when ``--velocity`` is given without ``--position``. The pre-processing
is a preset (:data:`teleop_mj.motor.identification.PRESETS`, docs/algorithms.md §5.2):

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

``--plot`` also writes the seed's figures 10-13 as PNGs (:mod:`teleop_mj.output.estimation_plots`):
``fig10_ls_fit.png`` (V measured vs ls prediction, and w vs the ls model's response to V),
``fig11_rls.png``, ``fig12_adaptive.png`` (with the step gain against the stability bound and the
divergence check) and ``fig13_rls_forgetting.png``: k(t) and tau(t). ``--reference K TAU`` adds dotted
reference lines (e.g. the seed's ``15.226487 1.212946``).

The work is :func:`teleop_mj.apps.motor_identify.identify` (the gallery calls it too); this module parses the
options and prints the table.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

from teleop_mj.motor import identification as idf
from teleop_mj.apps.motor_identify import (  # noqa: F401  (re-exported: the names identify has always had)
    _NO_CUTOFF, MIN_R2, IdentifyOptions, fit_warnings, identify, preprocessing)
from teleop_mj.cli.arguments import out_dir_arg

__all__ = ["register", "run", "MIN_R2", "fit_warnings"]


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


def _cutoff(text: str) -> float | str:
    """``--cutoff``: a number [Hz] or ``none`` (checked with the other options by
    :func:`teleop_mj.apps.motor_identify.identify`)."""
    if text.strip().lower() == _NO_CUTOFF:
        return _NO_CUTOFF
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number [Hz] or none, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    opts = IdentifyOptions(**{f.name: getattr(args, f.name) for f in dataclasses.fields(IdentifyOptions)})
    r = identify(opts)  # no matplotlib with --plot: PlottingUnavailable, exit 1 (teleop_mj.cli)

    print(f"identify: {r.samples} samples, dt={r.dt:g} s, preset {args.preset}: {r.description}")
    print(f"  {'method':14s} {'k':>12s} {'tau [s]':>12s} {'R^2':>9s} {'NRMSE':>9s}  note")
    for name, res in r.results.items():
        note = ("DIVERGED: " + res.reason) if res.diverged else ""
        if name == "adaptive":
            note = f"g={r.gain:.4g} " + note
        if not r.report[name]["valid"] and not res.diverged:  # type: ignore[index]
            note = (note + " not valid, see warnings").strip()
        print(f"  {name:14s} {res.k:12.6g} {res.tau:12.6g} {res.r2:9.4f} {res.nrmse:9.4f}  {note}".rstrip())
    print(f"wrote {r.out}/identification.json" + "".join(f", {p}" for p in r.pngs))
    for line in r.warnings:
        print(f"teleop-mj: warning: {line}", file=sys.stderr)
    return 0
