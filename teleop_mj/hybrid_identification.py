"""Identification of the Lawrence hybrid matrix H̄(jω) from the simulated loop (docs/algorithms.md §1.5(a)).

H̄ maps the port inputs (v_m, f_e) to the outputs (f_h, -v_s); four unknowns per frequency need two
independent experiments, both run through the real simulator (:func:`teleop_mj.simulate`) with *passive
terminations* on both ports and one exogenous excitation each:

* the master is held by a spring-damper hand, f_h = f_h* - K_h x_m - B_h v_m (the seed's operator PID
  without its integral: ``operator.type: pid`` with ``ki = 0`` and the reference x_ref = f_h*/K_h);
* the slave touches a bilateral spring-damper, f_e = f_e* + K_e x_s + B_e v_s (``environment.type:
  spring``, the seed's wall made bilateral); see :class:`Terminations`;

1. operator side: f_h* = multisine, f_e* = 0;
2. environment side: f_h* = 0, f_e* = multisine.

The terminations close the loop around the near-transparent two-port: driven by open-loop forces
(zero-impedance terminations) a transparent four-channel is a free mass pair with integrators and drifts
or diverges (γ = 0.9 at 2.8 s), while it is stable against the hand and the environment it was tuned
for. H̄ does not depend on the terminations: it is computed from the *measured* port variables, so any
LTI terminations that keep the loop stable and the two experiments independent give the same Ĥ.

The multisine is periodic with period P samples (Schroeder phases, ``operator.profile.type: multisine``),
so after discarding the transient a DFT over an integer number of periods has no leakage. At each
excited bin k::

    X = [[V_m¹, V_m²], [F_e¹, F_e²]],   Y = [[F_h¹, F_h²], [-V_s¹, -V_s²]],   Ĥ = Y X⁻¹

with cond(X) (rows scaled to unit max-magnitude, since they carry different units) checked before the
inverse, and the steady state checked (:func:`periodic_residual`: the last two periods must agree). The
sampled signals are the port variables: v(k) is MuJoCo's velocity at the sample, the forces are the
values held over [k, k+1).

The estimate is compared with the analytic H̄ (:mod:`teleop_mj.analysis`) in continuous time (s = jω,
the reference of docs/algorithms.md §1.5: errors come from sampling, holding and the force sensor's
one-sample latency) and in discrete time (z = exp(jω dt), sampled ports, the simulator's integrator: it
should agree to the residue of the transient).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from teleop_mj import analysis
from teleop_mj.config import Experiment, load_dict

__all__ = [
    "Excitation",
    "Terminations",
    "Identification",
    "multisine_harmonics",
    "port_spectra",
    "estimate_hybrid",
    "relative_errors",
    "identification_experiments",
    "periodic_residual",
    "model_lawrence",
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


@dataclass(frozen=True)
class Terminations:
    """The passive port terminations of both identification experiments.

    The defaults are the seed's scenario made passive and linear: its human-intention PID (kp 400 N/m,
    kd 40 N s/m) without the integral (ki/s² has a negative real part, -ki/ω²: a PID hand is not
    passive) holding the handle, and its wall (Ke 200 N/m, Be 10 N s/m) made bilateral, so that the
    slave stays in contact. They do not follow the config's own wall: the hybrid configs' Be = 100 N s/m,
    reflected to the master through a near-transparent four-channel with the force sensor's one-sample
    latency, destabilises γ = 0.9 (its unilateral wall chatters in its own run too).

    Attributes:
        hand_stiffness: K_h [N/m] of the hand holding the master (> 0: it also carries the operator
            excitation, x_ref = f_h*/K_h).
        hand_damping: B_h [N s/m] of the hand.
        environment_stiffness: K_e [N/m] of the bilateral spring the slave touches (rest at x = 0).
        environment_damping: B_e [N s/m] of that spring.
    """

    hand_stiffness: float = 400.0
    hand_damping: float = 40.0
    environment_stiffness: float = 200.0
    environment_damping: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hand_stiffness) and self.hand_stiffness > 0):
            raise ValueError(f"hand_stiffness: must be > 0 N/m (got {self.hand_stiffness})")
        for key in ("hand_damping", "environment_stiffness", "environment_damping"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{key}: must be >= 0 (got {value})")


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
        excitation: what was applied. terminations: the port terminations of both runs.
        residual: :func:`periodic_residual` of the two runs (the larger) [-].
        stable: both runs completed. seconds: wall time of both runs [s].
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
    terminations: Terminations
    residual: float
    stable: bool
    seconds: float


def identification_experiments(
    experiment: Experiment, excitation: Excitation, terminations: Terminations | None = None,
) -> tuple[Experiment, Experiment]:
    """The two experiments of docs/algorithms.md §1.5(a) derived from ``experiment`` (same devices, gains,
    channel, sensors), both with the passive terminations and one excitation each.

    Operator: ``type: pid`` with ``kp = K_h``, ``kd = B_h``, ``ki = 0`` (a spring-damper hand) whose
    reference carries the excitation, x_ref = f_h*(t) / K_h (multisine in the first experiment, zero in
    the second), so f_h = f_h* - K_h x_m - B_h v_m. Environment: ``type: spring`` at x = 0 with ``K_e``,
    ``B_e`` and the exogenous ``profile`` f_e* (zero in the first, multisine in the second), so
    f_e = f_e* + K_e x_s + B_e v_s. Duration: ``periods * period`` samples. No Rerun recording.
    """
    term = terminations or Terminations()
    base = experiment.model_dump(mode="json")
    dt = experiment.sim.dt
    ex = excitation

    def multisine(amplitude: float) -> dict[str, Any]:
        return {"type": "multisine", "amplitude": amplitude, "period": ex.period * dt, "harmonics": list(ex.harmonics)}

    zero = {"type": "constant", "value": 0.0}
    out = []
    for x_ref, f_e in ((multisine(ex.amplitude_h / term.hand_stiffness), zero), (zero, multisine(ex.amplitude_e))):
        d = dict(base)
        d["sim"] = dict(base["sim"], duration=ex.periods * ex.period * dt)
        d["operator"] = {"type": "pid", "reference": x_ref, "kp": term.hand_stiffness, "ki": 0.0,
                         "kd": term.hand_damping}
        d["environment"] = {"type": "spring", "position": 0.0, "stiffness": term.environment_stiffness,
                            "damping": term.environment_damping, "profile": f_e}
        d["recording"] = {"rerun": False, "connect": None}
        out.append(load_dict(d, name=experiment.name))
    return out[0], out[1]


def periodic_residual(signals: dict[str, np.ndarray], *, period: int, harmonics: tuple[int, ...]) -> float:
    """How far the run is from its periodic steady state, at the excited bins.

    For each port signal (v_m, f_e, f_h, v_s), the DFT coefficients at DC and at ``harmonics`` of the last
    period and of the period before: ``max ||B_last - B_before|| / ||B_last||`` [-]. 0 for an exactly
    periodic response; a loop still in its transient or slowly diverging leaks into the bins, a drift
    (a ramp: the same per-period shape, offset) moves the DC bin, and both give a large value, while sensor
    noise (uncorrelated with the excitation) adds only ~ noise / sqrt(period).
    """
    bins = (0, *harmonics)
    worst = 0.0
    for name in ("v_m", "f_e", "f_h", "v_s"):
        y = np.asarray(signals[name], dtype=float)
        if y.size < 2 * period:
            return math.inf
        last, before = (port_spectra(w, period=period, skip=0, harmonics=bins)
                        for w in (y[-period:], y[-2 * period: -period]))
        norm = float(np.linalg.norm(last))
        worst = max(worst, float(np.linalg.norm(last - before)) / norm if norm > 0 else 0.0)
    return worst


def model_lawrence(experiment: Experiment, frequency_hz: np.ndarray, *, domain: str) -> np.ndarray:
    """The analytic H̄ the identification is compared with, complex (k, 2, 2).

    ``continuous``: s = jω. ``discrete``: z = exp(jω dt) on sampled-velocity ports (what the simulator
    records), with the simulator's integrator for both devices, backward-difference accelerations, z^-N
    delays and the slave force sensor's one-sample latency. Only H̄ is evaluated (no pole check), so a
    long delay costs nothing (:func:`teleop_mj.analysis.analyze_experiment` also runs Llewellyn's test).
    """
    from teleop_mj.architectures.four_channel import gains_of

    g, sim = gains_of(experiment), experiment.sim
    plants = None
    if domain == "discrete":
        plants = tuple(
            analysis.PlantDiscretization.mujoco(z.mass, z.damping, sim.dt, substeps=sim.substeps,
                                                integrator=sim.integrator)
            for z in (g.z_m, g.z_s)
        )
    ops = analysis.channel_operators(
        g, 2.0 * np.pi * np.asarray(frequency_hz, dtype=float), domain=domain, dt=sim.dt,
        delay_samples=experiment.channel.delay, port_velocity="sample", plants=plants,
    )
    return analysis.lawrence_matrix(ops)


#: Largest periodic residual accepted: beyond it the loop has not settled (drift, slow divergence). A
#: settled noise-free loop gives < 1e-8; noisy sensors (process noise through the controllers) ~ 0.02.
MAX_RESIDUAL = 0.05


def identify(
    experiment: Experiment,
    *,
    excitation: Excitation | None = None,
    terminations: Terminations | None = None,
    simulate: Callable[[Experiment], Any] | None = None,
) -> Identification:
    """Run both experiments through the simulator and identify H̄ at the excited bins.

    Args:
        experiment: a validated four_channel / pp / pf experiment (its operator and environment are
            replaced by the terminations; everything else is kept).
        excitation: default :class:`Excitation` (P = 4000 samples, 12 bins, 6 periods, 3 discarded).
        terminations: default :class:`Terminations` (the seed's hand and wall, passive and bilateral).
        simulate: ``experiment -> Result`` (default :func:`teleop_mj.sim.simulate`).

    Raises:
        ValueError: an architecture without a hybrid model, a run that diverged or oscillates, or one that
            did not reach its periodic steady state (residual > :data:`MAX_RESIDUAL`).
    """
    import time

    if simulate is None:
        from teleop_mj.sim import simulate
    ex = excitation or Excitation()
    term = terminations or Terminations()
    e1, e2 = identification_experiments(experiment, ex, term)
    t0 = time.perf_counter()
    r1, r2 = simulate(e1), simulate(e2)
    seconds = time.perf_counter() - t0
    stable = bool(r1.stable and r2.stable)
    if not stable:
        bad = r1 if not r1.stable else r2  # diverged, or a limit cycle that spoils the periodic steady state
        raise ValueError(f"identification run {bad.stability} with hand K_h = {term.hand_stiffness:g} N/m, "
                         f"B_h = {term.hand_damping:g} N s/m, environment K_e = {term.environment_stiffness:g} "
                         f"N/m, B_e = {term.environment_damping:g} N s/m: {bad.metrics['stability_reason']}")
    residual = max(periodic_residual(r.signals, period=ex.period, harmonics=ex.harmonics) for r in (r1, r2))
    if not residual <= MAX_RESIDUAL:
        raise ValueError(f"identification runs not periodic after {ex.periods} periods (residual {residual:.2g} "
                         f"> {MAX_RESIDUAL:g}): the loop with its terminations is not settled")
    h, cond = estimate_hybrid(r1.signals, r2.signals, period=ex.period, skip=ex.transient_periods, harmonics=ex.harmonics)
    f = ex.frequency_hz(experiment.sim.dt)
    cont = model_lawrence(experiment, f, domain="continuous")
    disc = model_lawrence(experiment, f, domain="discrete")
    rel_c, err_c = relative_errors(h, cont)
    rel_d, err_d = relative_errors(h, disc)
    return Identification(
        frequency_hz=f, lawrence=h, condition=cond, analytic=cont, analytic_discrete=disc,
        error=err_c, error_discrete=err_d, entry_error=rel_c, entry_error_discrete=rel_d,
        excitation=ex, terminations=term, residual=residual, stable=stable, seconds=seconds,
    )
