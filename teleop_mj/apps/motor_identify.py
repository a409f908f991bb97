"""DC-motor k and tau by LS, RLS and the gradient law from a voltage/position log: what ``teleop-mj
identify`` does (docs/algorithms.md §5.2, seed §4, Figs. 10-13), as a library function (:func:`identify`)
the command (:mod:`teleop_mj.cli.commands.identify`, whose docstring describes the outputs) and the gallery
(:mod:`teleop_mj.apps.gallery`) both call.

Model V = (tau/k) dw/dt + (1/k) w, beta = [tau/k, 1/k]; the regressors are pre-processed by a preset of
:data:`teleop_mj.motor.identification.PRESETS` with single fields overridden. Writes ``identification.json``
(and with ``plot`` ``fig10_ls_fit.png``, ``fig11_rls.png``, ``fig12_adaptive.png``,
``fig13_rls_forgetting.png``) into ``out``, all or nothing.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj.motor import identification as idf
from teleop_mj.io import logs
from teleop_mj.errors import ConfigError, InputError
from teleop_mj.apps.motor_estimate import PlottingUnavailable, require_plotting
from teleop_mj.io.outputs import check_out_dir, default_out, staged

__all__ = ["MIN_R2", "NO_CUTOFF", "IdentifyOptions", "IdentifyRun", "PlottingUnavailable", "fit_warnings",
           "identify", "preprocessing"]

#: Below this R^2 of V a fit is flagged (``valid`` false, a warning).
MIN_R2 = 0.9

#: ``cutoff`` value meaning "no low-pass" (``--cutoff none``).
NO_CUTOFF = "none"
_NO_CUTOFF = NO_CUTOFF


@dataclass(frozen=True)
class IdentifyOptions:
    """The settings of one identification (the ``teleop-mj identify`` options, same names and defaults).

    Attributes:
        input: the log. out: output directory (None: ``runs/<input stem>/``). time, position, velocity,
            voltage: column names (None: defaults; ``velocity`` without ``position`` is the source).
        preset: pre-processing preset; estimator, q, r, p0, cutoff [Hz] (or :data:`NO_CUTOFF`),
            voltage_timing: its fields overridden when not None.
        lam: RLS forgetting factor in (0, 1]. delta: RLS P0 = delta I. gain: gradient-law gain g (None:
            ``gain_fraction`` times the stability bound). normalized: normalised gradient law.
        forgetting: lam of the extra run ``rls_forgetting``, in (0, 1). keep_leading_zeros: keep leading
            all-zero rows. plot: also draw Figs. 10-13. reference: (k, tau) drawn as reference lines,
            labelled ``reference_name``.
    """

    input: str | Path
    out: Path | None = None
    time: str | None = None
    position: str | None = None
    velocity: str | None = None
    voltage: str | None = None
    preset: str = idf.DEFAULT_PRESET
    estimator: str | None = None
    q: float | None = None
    r: float | None = None
    p0: float | None = None
    cutoff: float | str | None = None
    voltage_timing: str | None = None
    lam: float = 1.0
    delta: float = 1e3
    gain: float | None = None
    gain_fraction: float = 1e-3
    normalized: bool = False
    forgetting: float = 0.999
    keep_leading_zeros: bool = False
    plot: bool = False
    reference: tuple[float, float] | list[float] | None = None
    reference_name: str = "reference"


@dataclass(frozen=True)
class IdentifyRun:
    """What :func:`identify` wrote: ``out``, ``report`` (``identification.json``), ``pngs`` (file names),
    ``samples``, ``dt`` [s], ``description`` (of the regressors), ``results`` (method ->
    :class:`~teleop_mj.motor.identification.IdentificationResult`), ``gain`` (the gradient law's g) and
    ``warnings`` (why a method is not ``valid``)."""

    out: Path
    report: dict
    pngs: list[str]
    samples: int
    dt: float
    description: str
    results: dict[str, idf.IdentificationResult]
    gain: float
    warnings: list[str]


def preprocessing(args: IdentifyOptions) -> idf.Preprocessing:
    """The preset ``args.preset`` with the fields given in ``args`` (not None) replaced."""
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


def _check_options(args: IdentifyOptions) -> None:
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


def _write_plots(tmp: Path, args: IdentifyOptions, sig: logs.Signals, reg: idf.Regressors,
                 results: dict[str, idf.IdentificationResult], *, gain: float, bound: float) -> list[Path]:
    from teleop_mj.output import estimation_plots
    from teleop_mj.apps.motor_estimate import position_unit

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


def identify(args: IdentifyOptions) -> IdentifyRun:
    """Identify k and tau from ``args.input`` by ``ls``, ``rls``, ``adaptive`` and ``rls_forgetting`` and
    write ``identification.json`` (and the figures with ``plot``) into ``args.out``.

    Checked before any work: ``out``, the options, the preset, matplotlib when ``plot``
    (:class:`~teleop_mj.errors.PlottingUnavailable`), then the log.

    Raises:
        ConfigError: an unusable ``out`` or option, a cutoff at or above the Nyquist frequency.
        InputError: an unreadable log, a motor that does not move, no excitation, non-finite regressors.
    """
    out = args.out if args.out is not None else default_out(Path(args.input).stem)
    check_out_dir(out)  # before reading the log and identifying
    _check_options(args)
    try:
        pre = preprocessing(args)
    except ValueError as exc:
        raise ConfigError(f"--preset {args.preset}: {exc}") from None
    if args.plot:
        require_plotting()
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
    return IdentifyRun(out=out, report=report, pngs=pngs, samples=int(sig.t.size), dt=sig.dt,
                       description=reg.description, results=results, gain=gain, warnings=warnings)
