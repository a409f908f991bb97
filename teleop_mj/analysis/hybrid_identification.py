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
inverse, and the steady state checked (:func:`periodic_residual`: the last two periods must agree at DC
and the excited bins, up to the noise estimated from the bins that are not excited). The
sampled signals are the port variables: v(k) is MuJoCo's velocity at the sample, the forces are the
values held over [k, k+1).

The estimate is compared with the analytic H̄ (:mod:`teleop_mj.analysis.hybrid`) in continuous time (s = jω,
the reference of docs/algorithms.md §1.5: errors come from sampling, holding and the force sensor's
one-sample latency) and in discrete time (z = exp(jω dt), sampled ports, the simulator's integrator: it
should agree to the residue of the transient).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from teleop_mj.analysis import hybrid as analysis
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
    "noise_threshold",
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
        environment_stiffness: K_e [N/m] of the bilateral spring the slave touches (rest at x = 0; > 0,
            as ``environment.stiffness``).
        environment_damping: B_e [N s/m] of that spring.
    """

    hand_stiffness: float = 400.0
    hand_damping: float = 40.0
    environment_stiffness: float = 200.0
    environment_damping: float = 10.0

    def __post_init__(self) -> None:
        # Both stiffnesses > 0: the hand's carries the excitation, the spring's is environment.stiffness
        # (> 0 in the config schema).
        for key in ("hand_stiffness", "environment_stiffness"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{key}: must be > 0 N/m (got {value})")
        for key in ("hand_damping", "environment_damping"):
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


#: Noise bins per tested bin of :func:`periodic_residual` (odd: their median is one order statistic).
NOISE_BINS = 21
#: Per-bin false-alarm probability of :func:`periodic_residual`'s noise threshold (pure noise exceeds it
#: with this probability; 13 bins x 4 signals x 2 runs of the default excitation: ~1 % in all).
FALSE_ALARM = 1e-4


def noise_threshold(noise_bins: int, false_alarm: float) -> float:
    """The factor c with P(|D|² > c · median of ``noise_bins`` |D_j|²) = ``false_alarm`` under pure noise.

    D, D_j are period-to-period DFT differences of stationary (Gaussian or, over a long period, CLT-
    Gaussian) noise with locally the same spectrum: |D|²/σ² and |D_j|²/σ² are independent Exp(1), so
    (Rényi's representation of the r-th order statistic of n exponentials, r = (n + 1)/2 the median,
    E_(r) = Σ_{i=1..r} Z_i/(n - i + 1)) P(|D|² > c E_(r)) = E[exp(-c E_(r))] = Π_{i=1..r} (n-i+1)/(n-i+1+c),
    decreasing in c from 1; solved by bisection. n = 21, α = 1e-4: c = 20.4 (|D| > 4.5 × the median |D_j|).

    Args:
        noise_bins: n, odd, >= 1. false_alarm: α in (0, 1).
    """
    n = int(noise_bins)
    if n < 1 or n % 2 == 0:
        raise ValueError(f"noise_bins: an odd count >= 1 (got {noise_bins})")
    if not 0.0 < false_alarm < 1.0:
        raise ValueError(f"false_alarm: must be in (0, 1) (got {false_alarm})")
    m = np.arange(n, n - (n + 1) // 2, -1, dtype=float)  # n - i + 1, i = 1..r

    def log_p(c: float) -> float:
        return -float(np.sum(np.log1p(c / m)))

    target, lo, hi = math.log(false_alarm), 0.0, 1.0
    while log_p(hi) > target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if log_p(mid) > target else (lo, mid)
        if hi - lo <= 1e-12 * hi:
            break
    return hi


def periodic_residual(
    signals: dict[str, np.ndarray],
    *,
    period: int,
    harmonics: tuple[int, ...],
    noise_bins: int = NOISE_BINS,
    false_alarm: float = FALSE_ALARM,
) -> float:
    """How far the run is from its periodic steady state at DC and the excited bins, beyond its noise [-].

    For each port signal (v_m, f_e, f_h, v_s), with B_last, B_before the DFT coefficients (the
    :func:`port_spectra` convention) of the last period and of the period before and D = B_last - B_before
    at every bin below Nyquist:

    * a periodic response cancels from D at *every* bin; what is left is the non-periodic part: a loop still
      in its transient or slowly diverging (at and around the excited bins), a drift (a ramp: the same
      per-period shape offset, D at DC only), and the noise, which in a loop driven by sensor noise is
      present at every bin, excited or not;
    * the noise level at each tested bin k (DC and ``harmonics``) is estimated from the ``noise_bins``
      nearest *noise bins* (bins 1..⌈P/2⌉-1 that are not excited), by the median of |D_j|² (robust to the
      leakage of a growing response into the bins next to the excited ones; local, because the noise that
      went through the loop is coloured: raw backward differences make it rise with frequency);
    * a tested bin counts only if its change is significant, |D_k|² > c_k · median_k, with
      c_k = :func:`noise_threshold` (n, α) for k > 0 (pure noise exceeds it with probability α) and 2 c at
      DC, where D_0 is real (|D_0|²/σ² ~ χ²₁: P(χ²₁ > 2 c M) = E[erfc(sqrt(c M))] <= E[exp(-c M)] = α);
      a significant bin counts with its whole change, e_k = |D_k| (else e_k = 0).

    Returns ``max over the signals of ||e|| / ||B_last||`` (norms over DC and the excited bins): 0 for an
    exactly periodic response and, with probability >= 1 - (1 + len(harmonics)) α per signal, for a
    settled noisy one; for a noise-free run (no noise bins, or nothing in them) it is the plain relative
    change ||D|| / ||B_last|| at those bins. :func:`identify` compares it with :data:`MAX_RESIDUAL`: a run
    is refused only if its period-to-period change is both significant (beyond the noise at false-alarm
    probability α per bin) and material (> 5 % of the response). A change hidden in the noise at every
    tested bin (below ~4.5 times the median noise |D_j| around each, n = 21, α = 1e-4) is not seen: the
    estimate Ĥ is then as uncertain as the noise makes it anyway; so is a decaying transient whose
    difference spectrum is as smooth around the tested bins as noise (it enters Ĥ as noise would: the
    noise-free configs are checked against the sampled-loop model as well). ``noise_bins = 0`` gives the plain,
    noise-unaware relative change. The criterion is stated in docs/hybrid.md.

    Args:
        signals: ``v_m, f_e, f_h, v_s``, each (n,) with n >= 2 period (else inf).
        period: P [samples]. harmonics: the excited bins (multiples of 1/P), DC is added.
        noise_bins: n, odd (fewer if fewer noise bins exist: the largest odd count available), or 0.
        false_alarm: α, per tested bin.
    """
    bins = np.asarray((0, *harmonics), dtype=int)
    nyquist = (period + 1) // 2  # bins 1..nyquist-1 are complex; P/2 (even P) is real and left out
    noise = np.setdiff1d(np.arange(1, nyquist), bins)
    if noise_bins != 0 and (noise_bins < 0 or noise_bins % 2 == 0):
        raise ValueError(f"noise_bins: an odd count >= 1, or 0 (got {noise_bins})")
    n = 0 if noise_bins == 0 else max(0, min(int(noise_bins), noise.size - (1 - noise.size % 2)))
    if n > 0:
        c = noise_threshold(n, false_alarm)
        factor = np.where(bins == 0, 2.0 * c, c)
        near = np.stack([noise[np.argsort(np.abs(noise - k), kind="stable")[:n]] for k in bins])  # (k+1, n)
    worst = 0.0
    for name in ("v_m", "f_e", "f_h", "v_s"):
        y = np.asarray(signals[name], dtype=float)
        if y.size < 2 * period:
            return math.inf
        last = np.fft.rfft(y[-period:]) * (2.0 / period)
        d = last - np.fft.rfft(y[-2 * period: -period]) * (2.0 / period)
        excess = np.abs(d[bins])
        if n > 0:
            level = np.median(np.abs(d[near]) ** 2, axis=1)  # (k+1,): n odd, one order statistic
            excess = np.where(excess ** 2 > factor * level, excess, 0.0)
        norm = float(np.linalg.norm(last[bins]))
        worst = max(worst, float(np.linalg.norm(excess)) / norm if norm > 0 else 0.0)
    return worst


def model_lawrence(experiment: Experiment, frequency_hz: np.ndarray, *, domain: str) -> np.ndarray:
    """The analytic H̄ the identification is compared with, complex (k, 2, 2).

    ``continuous``: s = jω. ``discrete``: z = exp(jω dt) on sampled-velocity ports (what the simulator
    records), with the simulator's integrator for both devices, backward-difference accelerations, z^-N
    delays and the slave force sensor's one-sample latency. Only H̄ is evaluated (no pole check), so a
    long delay costs nothing (:func:`teleop_mj.analysis.hybrid.analyze_experiment` also runs Llewellyn's test).
    """
    from teleop_mj.core.couplings.four_channel import gains_of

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


#: Largest periodic residual accepted (:func:`periodic_residual`, the change beyond the noise threshold):
#: beyond it the loop has not settled (drift, slow divergence). A settled noise-free loop gives < 1e-8;
#: the noisy configs (fig05, fig06 with raw differences, the Kalman one), whose plain period-to-period
#: change, noise included, is 0.01..0.12, give 0 (fig06 with the default excitation: 0.015, its f_e DC bin).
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
        simulate: ``experiment -> Result`` (default :func:`teleop_mj.core.loop.simulate`).

    Raises:
        ValueError: an architecture without a hybrid model, a run that diverged or oscillates, or one that
            did not reach its periodic steady state (a period-to-period change beyond the noise threshold
            larger than :data:`MAX_RESIDUAL`, :func:`periodic_residual`).
    """
    import time

    if simulate is None:
        from teleop_mj.core.loop import simulate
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
                         f"> {MAX_RESIDUAL:g} beyond the noise): the loop with its terminations is not settled")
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
