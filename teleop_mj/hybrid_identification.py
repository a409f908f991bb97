"""Identification of the Lawrence hybrid matrix H̄(jω) from the simulated loop (ALGORITHMS.md §1.5).

H̄ maps the port inputs (v_m, f_e) to the outputs (f_h, -v_s); four unknowns per frequency need two
independent experiments, both run through the real simulator (:func:`teleop_mj.simulate`):

1. operator side: an open-loop operator force f_h(t) = multisine, the environment force f_e = 0;
2. environment side: f_h = 0, an exogenous environment force f_e(t) = multisine
   (``environment.type: force``: the slave pushes the environment with f_e, the environment pushes the
   slave with -f_e; no wall).

The multisine is periodic with period P samples (Schroeder phases, ``operator.profile.type: multisine``),
so after discarding the transient a DFT over an integer number of periods has no leakage. At each
excited bin k::

    X = [[V_m¹, V_m²], [F_e¹, F_e²]],   Y = [[F_h¹, F_h²], [-V_s¹, -V_s²]],   Ĥ = Y X⁻¹

with cond(X) (rows scaled to unit max-magnitude, since they carry different units) checked before the
inverse. The sampled signals are the port variables: v(k) is MuJoCo's velocity at the sample, the forces
are the values held over [k, k+1).

The estimate is compared with the analytic H̄ (:mod:`teleop_mj.analysis`) in continuous time (s = jω,
the reference of ALGORITHMS.md §1.5: errors come from sampling, holding and the force sensor's one-sample
latency) and in discrete time (z = exp(jω dt), sampled ports, the simulator's integrator: it should agree
to the residue of the transient).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from teleop_mj import analysis
from teleop_mj.config import Experiment, load_dict

__all__ = [
    "Excitation",
    "Identification",
    "multisine_harmonics",
    "port_spectra",
    "estimate_hybrid",
    "relative_errors",
    "identification_experiments",
    "identify",
]


@dataclass(frozen=True)
class Excitation:
    """The periodic excitation of both experiments.

    Attributes:
        period: period of the multisine [samples]; frequency resolution 1/(period dt) [Hz].
        harmonics: excited bins (multiples of the fundamental), strictly increasing, >= 1, < period/2.
        periods: periods simulated per experiment.
        transient_periods: leading periods discarded before the DFT (then periods - transient_periods are used).
        amplitude_h: amplitude of each cosine of the operator force [N].
        amplitude_e: amplitude of each cosine of the environment force [N].
    """

    period: int = 4000
    harmonics: tuple[int, ...] = (2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 80)
    periods: int = 6
    transient_periods: int = 3
    amplitude_h: float = 1.0
    amplitude_e: float = 1.0

    def __post_init__(self) -> None:
        h = np.asarray(self.harmonics)
        if self.period < 4:
            raise ValueError(f"period: at least 4 samples (got {self.period})")
        if h.size == 0 or np.any(h < 1) or np.any(np.diff(h) <= 0) or np.any(2 * h >= self.period):
            raise ValueError(f"harmonics: strictly increasing bins in [1, period/2) (got {self.harmonics})")
        if not 0 <= self.transient_periods < self.periods:
            raise ValueError(
                f"transient_periods: must be in [0, periods) (got {self.transient_periods}, periods {self.periods})"
            )
        if not (self.amplitude_h > 0 and self.amplitude_e > 0):
            raise ValueError(f"amplitude_h, amplitude_e: must be > 0 (got {self.amplitude_h}, {self.amplitude_e})")

    def frequency_hz(self, dt: float) -> np.ndarray:
        """Excited frequencies [Hz], shape (k,)."""
        return np.asarray(self.harmonics, dtype=float) / (self.period * dt)


def multisine_harmonics(*, period: int, dt: float, fmin: float, fmax: float, count: int) -> tuple[int, ...]:
    """About ``count`` log-spaced distinct bins between fmin and fmax [Hz] for a period of ``period`` samples."""
    f0 = 1.0 / (period * dt)
    lo, hi = max(1, int(np.ceil(fmin / f0))), min(period // 2 - 1, int(np.floor(fmax / f0)))
    if hi < lo:
        raise ValueError(f"fmin, fmax: no bin of {f0:g} Hz resolution in [{fmin}, {fmax}] Hz below Nyquist")
    bins = np.unique(np.round(np.geomspace(lo, hi, max(count, 1))).astype(int))
    return tuple(int(b) for b in bins)


def port_spectra(signal: np.ndarray, *, period: int, skip: int, harmonics: tuple[int, ...]) -> np.ndarray:
    """DFT coefficients of a sampled periodic response at the excited bins.

    Args:
        signal: (n,) samples; the window is ``signal[skip*period : skip*period + m*period]`` with m the
            number of whole periods left.
        period: [samples]. skip: leading periods dropped. harmonics: bins (multiples of 1/period).

    Returns:
        complex (k,): (2/L) Σ y(j) exp(-2πi m h j / L) over the window of L = m period samples (the
        cosine amplitude convention; only ratios matter for Ĥ).
    """
    y = np.asarray(signal, dtype=float)
    m = (y.size - skip * period) // period
    if m < 1:
        raise ValueError(f"signal: {y.size} samples hold no whole period after skipping {skip} of {period}")
    w = y[skip * period: (skip + m) * period]
    spec = np.fft.rfft(w) * (2.0 / w.size)
    return spec[m * np.asarray(harmonics, dtype=int)]


def estimate_hybrid(
    exp1: dict[str, np.ndarray],
    exp2: dict[str, np.ndarray],
    *,
    period: int,
    skip: int,
    harmonics: tuple[int, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """Ĥ = Y X⁻¹ per excited bin from two experiments' signals (``v_m, f_e, f_h, v_s``, each (n,)).

    Returns:
        (h, cond): h complex (k, 2, 2); cond (k,), the 2-norm condition number of X with each row
        scaled to unit max-magnitude (a velocity row and a force row). h is NaN where X is singular.
    """
    spec = [
        {name: port_spectra(e[name], period=period, skip=skip, harmonics=harmonics) for name in ("v_m", "f_e", "f_h", "v_s")}
        for e in (exp1, exp2)
    ]
    x = np.stack([np.stack([spec[0]["v_m"], spec[1]["v_m"]], -1), np.stack([spec[0]["f_e"], spec[1]["f_e"]], -1)], -2)
    y = np.stack([np.stack([spec[0]["f_h"], spec[1]["f_h"]], -1), np.stack([-spec[0]["v_s"], -spec[1]["v_s"]], -1)], -2)
    scale = np.max(np.abs(x), axis=-1, keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    cond = np.linalg.cond(x / scale)
    h = np.full(x.shape, np.nan, dtype=complex)
    ok = np.isfinite(cond) & (cond < 1e12)
    # Ĥ X = Y  <=>  Xᵀ Ĥᵀ = Yᵀ
    h[ok] = np.swapaxes(np.linalg.solve(np.swapaxes(x[ok], -1, -2), np.swapaxes(y[ok], -1, -2)), -1, -2)
    return h, cond


def relative_errors(estimate: np.ndarray, reference: np.ndarray, *, zero: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Per-entry and per-frequency relative errors of a (k, 2, 2) estimate against a reference.

    Entries whose reference magnitude is <= ``zero`` (SI units; e.g. H̄22 ≡ 0 at the force conditions)
    have no relative error: they are NaN in the per-entry array, skipped in the per-frequency maximum,
    and their absolute error is what to look at.

    Returns:
        (per_entry (k, 2, 2), per_frequency (k,) = max over the entries with a relative error).
    """
    ref_abs = np.abs(reference)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(ref_abs > zero, np.abs(estimate - reference) / ref_abs, np.nan)
    flat = rel.reshape(rel.shape[0], -1)
    per_f = np.array([np.nanmax(r) if np.any(np.isfinite(r)) else np.nan for r in flat])
    return rel, per_f


@dataclass(frozen=True)
class Identification:
    """Identified H̄ at the excited bins, with the analytic references.

    Attributes:
        frequency_hz: excited frequencies [Hz], shape (k,).
        lawrence: identified H̄, complex (k, 2, 2).
        condition: cond(X) per bin (rows scaled), (k,).
        analytic: continuous-time analytic H̄(jω), (k, 2, 2).
        analytic_discrete: discrete-time analytic H̄(e^{jω dt}) on sampled ports with the simulator's
            integrator and force-sensor latency, (k, 2, 2).
        error, error_discrete: max relative entry error per bin vs ``analytic`` / ``analytic_discrete``, (k,).
        entry_error, entry_error_discrete: per-entry relative errors (NaN where the reference is 0), (k, 2, 2).
        excitation: what was applied. stable: both runs completed. seconds: wall time of both runs [s].
    """

    frequency_hz: np.ndarray
    lawrence: np.ndarray
    condition: np.ndarray
    analytic: np.ndarray
    analytic_discrete: np.ndarray
    error: np.ndarray
    error_discrete: np.ndarray
    entry_error: np.ndarray
    entry_error_discrete: np.ndarray
    excitation: Excitation
    stable: bool
    seconds: float


def identification_experiments(experiment: Experiment, excitation: Excitation) -> tuple[Experiment, Experiment]:
    """The two experiments of §1.5 derived from ``experiment`` (same devices, gains, channel, sensors).

    Operator: open-loop force (multisine in the first, zero in the second). Environment:
    ``type: force`` (zero in the first, multisine in the second). Duration: ``periods * period`` samples.
    No Rerun recording.
    """
    base = experiment.model_dump(mode="json")
    dt = experiment.sim.dt
    ex = excitation

    def multisine(amplitude: float) -> dict[str, Any]:
        return {"type": "multisine", "amplitude": amplitude, "period": ex.period * dt, "harmonics": list(ex.harmonics)}

    zero = {"type": "constant", "value": 0.0}
    out = []
    for f_h, f_e in ((multisine(ex.amplitude_h), zero), (zero, multisine(ex.amplitude_e))):
        d = dict(base)
        d["sim"] = dict(base["sim"], duration=ex.periods * ex.period * dt)
        d["operator"] = {"type": "force", "profile": f_h}
        d["environment"] = dict(base["environment"], type="force", profile=f_e)
        d["recording"] = {"rerun": False, "connect": None}
        out.append(load_dict(d, name=experiment.name))
    return out[0], out[1]


def identify(
    experiment: Experiment,
    *,
    excitation: Excitation | None = None,
    simulate: Callable[[Experiment], Any] | None = None,
) -> Identification:
    """Run both experiments through the simulator and identify H̄ at the excited bins.

    Args:
        experiment: a validated four_channel / pp / pf experiment (its operator and environment are
            replaced; everything else is kept).
        excitation: default :class:`Excitation` (P = 4000 samples, 12 bins, 6 periods, 3 discarded).
        simulate: ``experiment -> Result`` (default :func:`teleop_mj.sim.simulate`).

    Raises:
        ValueError: an architecture without a hybrid model, or a run that diverged or oscillates.
    """
    import time

    if simulate is None:
        from teleop_mj.sim import simulate
    ex = excitation or Excitation()
    e1, e2 = identification_experiments(experiment, ex)
    t0 = time.perf_counter()
    r1, r2 = simulate(e1), simulate(e2)
    seconds = time.perf_counter() - t0
    stable = bool(r1.stable and r2.stable)
    if not stable:
        bad = r1 if not r1.stable else r2  # diverged, or a limit cycle that spoils the periodic steady state
        raise ValueError(f"identification run {bad.stability}: {bad.metrics['stability_reason']}")
    h, cond = estimate_hybrid(r1.signals, r2.signals, period=ex.period, skip=ex.transient_periods, harmonics=ex.harmonics)
    f = ex.frequency_hz(experiment.sim.dt)
    cont = analysis.analyze_experiment(e1, f, domain="continuous").lawrence
    disc = analysis.analyze_experiment(e1, f, domain="discrete", port_velocity="sample").lawrence
    rel_c, err_c = relative_errors(h, cont)
    rel_d, err_d = relative_errors(h, disc)
    return Identification(
        frequency_hz=f, lawrence=h, condition=cond, analytic=cont, analytic_discrete=disc,
        error=err_c, error_discrete=err_d, entry_error=rel_c, entry_error_discrete=rel_d,
        excitation=ex, stable=stable, seconds=seconds,
    )
