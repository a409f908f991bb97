"""``teleop-mj hybrid CONFIG [--set KEY=VALUE ...] [--fmin HZ --fmax HZ --points N] [--identify] [--out DIR]``.

Hybrid two-port analysis of a four_channel / pp / pf experiment (:mod:`teleop_mj.analysis.hybrid`); with
``--identify`` also H̄ identified from two multisine runs of the simulator with passive terminations
(:mod:`teleop_mj.analysis.hybrid_identification`). Writes into DIR (default ``runs/<config stem>/``), all or nothing:

* ``hybrid.json``: ``frequency_hz``; ``lawrence`` and ``hannaford`` with ``h11, h12, h21, h22`` each
  ``{re: [...], im: [...]}``; ``zt`` likewise; ``llewellyn`` with ``eta``, ``eta_min``,
  ``absolutely_stable``; with ``--identify``, ``identified`` shaped like ``lawrence`` plus its own
  ``frequency_hz`` (the excited bins), ``condition``, ``error_continuous`` and ``error_discrete`` (max
  relative entry error per bin against the continuous / discrete analytic H̄), ``residual`` (how far the
  runs are from periodic beyond their noise, :func:`~teleop_mj.analysis.hybrid_identification.periodic_residual`) and
  ``terminations`` (the hand and spring of both runs, ``--hand K_H B_H``, ``--spring K_E B_E``).
  Non-finite numbers (e.g. η where H̄12 H̄21 = 0) are written as null.
* ``hybrid.png``: magnitude and phase of the four H̄ entries, analytic (line) and identified (markers).

The document and the figure are library code (:mod:`teleop_mj.analysis.report`,
:mod:`teleop_mj.output.hybrid_figure`); this module parses, checks the arguments and prints.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from teleop_mj import config
from teleop_mj.analysis import hybrid as analysis
from teleop_mj.analysis.report import hybrid_report
from teleop_mj.cli.arguments import out_dir_arg
from teleop_mj.errors import ConfigError, InputError
from teleop_mj.io.outputs import check_out_dir, default_out, staged
from teleop_mj.output.hybrid_figure import write_figure

__all__ = ["register", "hybrid_report", "write_figure", "ARCHITECTURES"]

#: Architectures with a four-channel hybrid model (:data:`teleop_mj.analysis.hybrid.HYBRID_ARCHITECTURES`).
ARCHITECTURES = analysis.HYBRID_ARCHITECTURES
# The docs/algorithms.md §1.4 reference range, ω in [0.1, 1e3] rad/s.
_FMIN, _FMAX = 0.1 / (2 * math.pi), 1.0e3 / (2 * math.pi)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hybrid", help="hybrid matrices, transmitted impedance and Llewellyn stability")
    p.add_argument("config", help="experiment YAML file (architecture four_channel, pp or pf)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (repeatable)")
    p.add_argument("--fmin", type=float, default=_FMIN, metavar="HZ",
                   help="lowest frequency [Hz] (default 0.1 rad/s = 0.0159 Hz)")
    p.add_argument("--fmax", type=float, default=_FMAX, metavar="HZ",
                   help="highest frequency [Hz] (default 1000 rad/s = 159 Hz)")
    p.add_argument("--points", type=int, default=400, metavar="N", help="log-spaced frequencies (default 400)")
    p.add_argument("--domain", choices=("continuous", "discrete"), default="continuous",
                   help="s = jw (default), or z = exp(jw dt): the sampled loop with the simulator's integrator, "
                        "force-sensor latency and mean-velocity ports")
    p.add_argument("--identify", action="store_true",
                   help="also identify H̄ from two multisine runs of the simulator with passive terminations "
                        "(docs/algorithms.md §1.5(a))")
    p.add_argument("--hand", type=float, nargs=2, default=None, metavar=("K_H", "B_H"),
                   help="--identify: the hand holding the master, stiffness [N/m] > 0 and damping [N s/m] "
                        "(default 400 40, the seed's operator PD)")
    p.add_argument("--spring", type=float, nargs=2, default=None, metavar=("K_E", "B_E"),
                   help="--identify: the bilateral spring-damper at the slave, stiffness [N/m] > 0 and "
                        "damping [N s/m] (default 200 10, the seed's wall)")
    p.add_argument("--out", type=out_dir_arg, default=None, help="output directory (default runs/<config stem>/)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_main)


def _check_grid(args: argparse.Namespace) -> None:
    for key in ("fmin", "fmax"):
        value = getattr(args, key)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"--{key}: must be a finite frequency > 0 Hz (got {value})")
    if not args.fmin < args.fmax:
        raise InputError(f"--fmin: must be below --fmax (got {args.fmin} >= {args.fmax})")
    if args.points < 2:
        raise InputError(f"--points: need at least 2 (got {args.points})")
    for key in ("hand", "spring"):
        value = getattr(args, key)
        if value is None:
            continue
        if not args.identify:
            raise InputError(f"--{key}: only with --identify")
        k, b = value
        # Both stiffnesses > 0, as Terminations (and environment.stiffness) require: a 0 N/m spring was
        # let through here and refused later as a key of the config the user never wrote.
        if not (math.isfinite(k) and math.isfinite(b) and k > 0 and b >= 0):
            raise InputError(f"--{key}: stiffness > 0 and damping >= 0, finite (got {k:g} {b:g})")


def _main(args: argparse.Namespace) -> int:
    _check_grid(args)
    exp = config.load(args.config, args.overrides)
    out = args.out if args.out is not None else default_out(Path(args.config).stem)
    check_out_dir(out)  # before the analysis and the identification runs
    mjcf = exp.master.model is not None
    # architecture, channel.delay_back, an ideal channel: before any work
    analysis.check_experiment(exp, mjcf=mjcf)
    arch = exp.architecture.type
    if args.domain == "discrete" and args.fmax >= 0.5 / exp.sim.dt:
        raise InputError(f"--fmax: must be below the Nyquist frequency {0.5 / exp.sim.dt:g} Hz (got {args.fmax})")
    freq = analysis.frequency_grid(fmin=args.fmin, fmax=args.fmax, points=args.points)
    if mjcf:
        return _per_axis(args, exp, freq, out)
    result = analysis.analyze_experiment(exp, freq, domain=args.domain)
    ident = None
    if args.identify:
        from teleop_mj.analysis.hybrid_identification import Terminations, identify

        default = Terminations()
        hand = args.hand or (default.hand_stiffness, default.hand_damping)
        spring = args.spring or (default.environment_stiffness, default.environment_damping)
        try:
            ident = identify(exp, terminations=Terminations(*hand, *spring))
        except ConfigError:  # already names its key (e.g. the runs' sim.max_memory_mb)
            raise
        except ValueError as exc:  # a diverging identification run is a property of the config
            raise ConfigError(f"architecture: {exc}") from None
    with staged(out) as tmp:
        (tmp / "hybrid.json").write_text(json.dumps(hybrid_report(result, ident), indent=1) + "\n")
        write_figure(tmp / "hybrid.png", result, ident, title=exp.name)
    if not args.quiet:
        lw = result.llewellyn
        print(f"{exp.name}: {arch}, {args.domain}, {len(freq)} frequencies "
              f"{args.fmin:.4g}..{args.fmax:.4g} Hz, delay {exp.channel.delay} samples")
        print(f"  eta_min {lw.eta_min:.6g} at {lw.omega_min:.4g} rad/s; poles ok {lw.poles.ok if lw.poles else 'n/a'}; "
              f"absolutely stable {str(lw.absolutely_stable).lower()}")
        if ident is not None:
            t = ident.terminations
            print(f"  identified with hand K_h {t.hand_stiffness:g} N/m, B_h {t.hand_damping:g} N s/m and spring "
                  f"K_e {t.environment_stiffness:g} N/m, B_e {t.environment_damping:g} N s/m; periodic residual "
                  f"{ident.residual:.1e}")
            for f, ec, ed in zip(ident.frequency_hz, ident.error, ident.error_discrete):
                print(f"  identified {f:8.3f} Hz: max rel. error {100 * ec:7.3f} % (continuous), "
                      f"{100 * ed:.2e} % (discrete)")
        print(f"  wrote {out}/hybrid.json, hybrid.png")
    return 0


def _per_axis(args: argparse.Namespace, exp, freq, out: Path) -> int:
    """MJCF devices: one two-port per task axis where the task space is decoupled
    (:mod:`teleop_mj.analysis.task_hybrid`); ``hybrid.json`` holds ``frequency_hz``, ``task_space`` (each
    device's task-space mass, damping, stiffness matrices and the largest relative coupling found) and
    ``axes``: per axis the 1-DoF document; one figure ``hybrid_<axis>.png`` per axis."""
    from teleop_mj.analysis.task_hybrid import DECOUPLED_TOL, analyze_axes

    if args.identify:
        raise InputError("--identify: the identification runs are of the 1-DoF scene; MJCF devices take the "
                         "analytic per-axis analysis only")
    res = analyze_axes(exp, freq, domain=args.domain)  # ConfigError (exit 2) on coupled axes, before writing
    doc = {
        "frequency_hz": [float(f) for f in freq],
        "task_space": {
            "criterion": f"task-space mass, damping and stiffness diagonal at the initial pose (relative "
                         f"off-diagonal <= {DECOUPLED_TOL:g})",
            "coupling": res.coupling,
            **{side: {k: getattr(getattr(res, side), k).tolist() for k in ("mass", "damping", "stiffness")}
               for side in ("master", "slave")},
        },
        "axes": {a: hybrid_report(r) for a, r in zip(res.axes, res.results)},
    }
    with staged(out) as tmp:
        (tmp / "hybrid.json").write_text(json.dumps(doc, indent=1) + "\n")
        for a, r in zip(res.axes, res.results):
            write_figure(tmp / f"hybrid_{a}.png", r, None, title=f"{exp.name}: axis {a}")
    if not args.quiet:
        print(f"{exp.name}: {exp.architecture.type}, {args.domain}, {len(freq)} frequencies "
              f"{args.fmin:.4g}..{args.fmax:.4g} Hz, delay {exp.channel.delay} samples, {len(res.axes)} decoupled "
              f"task axes (coupling {res.coupling:.1e})")
        for i, (a, r) in enumerate(zip(res.axes, res.results)):
            lw = r.llewellyn
            print(f"  axis {a}: master {res.master.mass[i, i]:.6g} kg, {res.master.damping[i, i]:.6g} N s/m; slave "
                  f"{res.slave.mass[i, i]:.6g} kg, {res.slave.damping[i, i]:.6g} N s/m; eta_min {lw.eta_min:.6g}; "
                  f"absolutely stable {str(lw.absolutely_stable).lower()}")
        print(f"  wrote {out}/hybrid.json, " + ", ".join(f"hybrid_{a}.png" for a in res.axes))
    return 0
