"""Gray-box DC-motor identification by LS, RLS and the gradient adaptive law (docs/algorithms.md §5.2, seed §4).

Model (seed §4): ``tau dw/dt + w = k V``, rewritten linear in the parameters

.. math::

    V(t) = [\\dot\\omega(t)\\ \\ \\omega(t)]\\,\\beta,\\qquad \\beta = [\\tau/k,\\ 1/k]^T,\\qquad
    k = 1/\\beta_2,\\quad \\tau = \\beta_1/\\beta_2 .

The regressor rows are ``phi(k) = [domega/dt(k), omega(k)]`` (shape (n, 2)) and the output is the voltage
V (n,). :func:`motor_regressors` builds them from a logged position (Kalman estimates, docs/algorithms.md §5.1) or a
logged velocity; an optional low-pass filter is applied to V **and** to both regressors, so the linear
relation is preserved (docs/algorithms.md §5.2).

Pre-processing presets (:data:`PRESETS`, :class:`Preprocessing`):

* ``consistent`` (the default): RTS smoother (zero lag) with R = the encoder's quantisation variance
  ``step^2 / 12`` (:func:`encoder_resolution`), V and both regressors through the same zero-phase 5 Hz
  Butterworth, and V paired as a zero-order hold (``voltage_timing="hold"``, see :func:`motor_regressors`).
  It recovers k and tau of a motor nobody tuned it for (MuJoCo motor, k = 4.1, tau = 0.27 s, 500 Hz, and
  exact zero-order-hold data alike: 6e-6 in k, 4e-5 in tau).
* ``seed``: the seed's own (Kalman filter q = 1000, R = 1, V unfiltered, V(k) with the estimates of k). It
  reproduces the seed's k = 15.68, tau = 1.249 on the 500 Hz master log, but the filter's ~0.5 Hz lag on
  w and dw/dt and not on V biases it (docs/motor_identification.md).

k is in [unit/s per V] (rad/s/V for the motor logs), tau in [s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from teleop_mj.estimation import estimators as estimation
from teleop_mj.errors import DivergenceError

__all__ = [
    "Regressors",
    "Preprocessing",
    "PRESETS",
    "DEFAULT_PRESET",
    "VOLTAGE_TIMINGS",
    "encoder_resolution",
    "IdentificationResult",
    "motor_regressors",
    "parameters_from_beta",
    "least_squares",
    "recursive_least_squares",
    "gradient_adaptive",
    "gradient_gain_bound",
    "simulate_motor_velocity",
    "REGRESSOR_ESTIMATORS",
]

#: Batch estimators :func:`motor_regressors` accepts for position input.
REGRESSOR_ESTIMATORS = ("kf", "kf_ss", "rts")

#: How V(k) is paired with the regressors of sample k (see :func:`motor_regressors`).
VOLTAGE_TIMINGS = ("hold", "sample")


@dataclass(frozen=True)
class Preprocessing:
    """How the regressors are made from a log (the keyword arguments of :func:`motor_regressors`).

    Attributes:
        estimator: Kalman estimate of w and dw/dt from the position, one of :data:`REGRESSOR_ESTIMATORS`.
        q: jerk noise intensity [(unit/s^3)^2].
        r: position noise variance R [unit^2]; None: the quantisation variance ``step^2 / 12`` of the
            logged position (:func:`encoder_resolution`).
        p0: initial covariance scale.
        cutoff_hz: zero-phase low-pass of V and of both regressors [Hz]; None: unfiltered.
        filter_order: Butterworth order of that low-pass.
        voltage_timing: ``"hold"`` or ``"sample"`` (see :func:`motor_regressors`).
        trim_cycles: with a low-pass, drop ``trim_cycles / cutoff_hz`` seconds at each end (the start-up
            transients of the filter and of the smoother); 0 keeps every sample.
    """

    estimator: str = "rts"
    q: float = 1000.0
    r: float | None = None
    p0: float = 0.1
    cutoff_hz: float | None = 5.0
    filter_order: int = 2
    voltage_timing: str = "hold"
    trim_cycles: float = 2.5

    def __post_init__(self) -> None:
        if self.estimator not in REGRESSOR_ESTIMATORS:
            raise ValueError(f"unknown estimator {self.estimator!r}; expected one of {', '.join(REGRESSOR_ESTIMATORS)}")
        if self.voltage_timing not in VOLTAGE_TIMINGS:
            raise ValueError(f"unknown voltage_timing {self.voltage_timing!r}; expected one of "
                             f"{', '.join(VOLTAGE_TIMINGS)}")
        for name in ("q", "p0", "r", "cutoff_hz"):
            v = getattr(self, name)
            if v is None and name in ("r", "cutoff_hz"):
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.filter_order, int) and self.filter_order >= 1):
            raise ValueError(f"filter_order must be an integer >= 1, got {self.filter_order!r}")
        if not (math.isfinite(self.trim_cycles) and self.trim_cycles >= 0.0):
            raise ValueError(f"trim_cycles must be a finite number >= 0, got {self.trim_cycles!r}")

    def as_kwargs(self) -> dict[str, object]:
        """The keyword arguments of :func:`motor_regressors`."""
        return {"estimator": self.estimator, "q": self.q, "r": self.r, "p0": self.p0,
                "cutoff_hz": self.cutoff_hz, "filter_order": self.filter_order,
                "voltage_timing": self.voltage_timing, "trim_cycles": self.trim_cycles}


#: Named pre-processings: ``consistent`` (the default) and the seed's (see the module docstring).
PRESETS: dict[str, Preprocessing] = {
    "consistent": Preprocessing(),
    "seed": Preprocessing(estimator="kf", q=1000.0, r=1.0, p0=0.1, cutoff_hz=None, voltage_timing="sample",
                          trim_cycles=0.0),
}

#: The preset ``teleop-mj identify`` uses without ``--preset``.
DEFAULT_PRESET = "consistent"


def encoder_resolution(position: np.ndarray) -> float:
    """The position's quantisation step [unit]: its smallest non-zero sample-to-sample change, (n,) -> float.

    Differences below 1e-12 of the largest |position| are taken as floating-point rounding, not steps. The
    motor logs give 3.19579e-5 rad (= 2 pi / 196608). For a position that is not quantised this is only a
    lower bound of its noise; pass R explicitly then.

    Raises:
        ValueError: the position never changes (no step to measure).
    """
    y = np.asarray(position, dtype=float)
    d = np.abs(np.diff(y))
    floor = 1e-12 * float(np.max(np.abs(y))) if y.size else 0.0
    d = d[np.isfinite(d) & (d > floor)]
    if d.size == 0:
        raise ValueError("the position never changes: no quantisation step to measure")
    return float(np.min(d))


@dataclass(frozen=True)
class Regressors:
    """Identification data V = phi beta.

    Attributes:
        t: (n,) time [s].
        dt: sample time [s].
        phi: (n, 2) rows [domega/dt, omega].
        y: (n,) voltage [V] (filtered like phi when ``cutoff_hz`` was set).
        description: how they were made (source, estimator, filter), for reports.
        r: the Kalman R used [unit^2] (NaN for velocity input).
        trimmed: samples dropped at each end (``trim_cycles``); ``t``, ``phi`` and ``y`` hold the rest.
    """

    t: np.ndarray
    dt: float
    phi: np.ndarray
    y: np.ndarray
    description: str
    r: float = math.nan
    trimmed: int = 0


@dataclass(frozen=True)
class IdentificationResult:
    """One method's estimate.

    Attributes:
        method: ``"ls"``, ``"rls"`` or ``"adaptive"`` (``"adaptive_normalized"`` for the normalised law).
        beta: (2,) final [tau/k, 1/k]; NaN when the method diverged to non-finite values.
        k: gain [unit/s/V] = 1/beta_2.
        tau: time constant [s] = beta_1/beta_2.
        r2: coefficient of determination of V with the final beta (1 = perfect).
        nrmse: RMS(V - phi beta) / std(V).
        trajectory: (n, 2) beta after each sample (recursive methods), else None.
        diverged: the adaptive law left its stability bound or its estimates blew up (see ``reason``).
        reason: why ``diverged`` is set, else "".
        max_step_gain: max over k of the adaptive step gain Ts g |phi|^2 (/(1+|phi|^2) normalised);
            the law is guaranteed stable only while it is < 2. NaN for LS/RLS.
        violations: number of samples with step gain >= 2.
    """

    method: str
    beta: np.ndarray
    k: float
    tau: float
    r2: float
    nrmse: float
    trajectory: np.ndarray | None = None
    diverged: bool = False
    reason: str = ""
    max_step_gain: float = math.nan
    violations: int = 0

    def summary(self) -> dict[str, object]:
        """JSON-ready fields (no trajectory)."""
        out: dict[str, object] = {
            "k": _json_float(self.k),
            "tau": _json_float(self.tau),
            "beta": [_json_float(b) for b in self.beta],
            "r2": _json_float(self.r2),
            "nrmse": _json_float(self.nrmse),
        }
        if self.method.startswith("adaptive"):
            out.update(
                diverged=self.diverged,
                reason=self.reason,
                max_step_gain=_json_float(self.max_step_gain),
                violations=self.violations,
            )
        return out


def _json_float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _check_data(phi: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    phi = np.asarray(phi, dtype=float)
    y = np.asarray(y, dtype=float)
    if phi.ndim != 2 or phi.shape[1] != 2 or y.shape != (phi.shape[0],):
        raise ValueError(f"need phi (n, 2) and y (n,), got {phi.shape} and {y.shape}")
    if phi.shape[0] < 2:
        raise ValueError(f"need at least 2 samples, got {phi.shape[0]}")
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(y))):
        raise ValueError("phi or y contains NaN or inf")
    return phi, y


def parameters_from_beta(beta: np.ndarray) -> tuple[float, float]:
    """(k, tau) = (1/beta_2, beta_1/beta_2); NaN if beta_2 is 0 or beta is not finite."""
    b1, b2 = float(beta[0]), float(beta[1])
    if not (math.isfinite(b1) and math.isfinite(b2)) or b2 == 0.0:
        return math.nan, math.nan
    return 1.0 / b2, b1 / b2


def _result(method: str, beta: np.ndarray, phi: np.ndarray, y: np.ndarray, **extra: object) -> IdentificationResult:
    k, tau = parameters_from_beta(beta)
    if np.all(np.isfinite(beta)):
        res = y - phi @ beta
        ss_tot = float(np.sum((y - y.mean()) ** 2))
        r2 = 1.0 - float(np.sum(res**2)) / ss_tot if ss_tot > 0 else math.nan
        nrmse = float(np.sqrt(np.mean(res**2)) / np.std(y)) if np.std(y) > 0 else math.nan
    else:
        r2 = nrmse = math.nan
    return IdentificationResult(method=method, beta=np.asarray(beta, float), k=k, tau=tau, r2=r2, nrmse=nrmse,
                                **extra)  # type: ignore[arg-type]


def least_squares(phi: np.ndarray, y: np.ndarray) -> IdentificationResult:
    """Batch LS: beta = argmin ||phi beta - y||^2, by ``numpy.linalg.lstsq`` (docs/algorithms.md §5.2)."""
    phi, y = _check_data(phi, y)
    beta = np.linalg.lstsq(phi, y, rcond=None)[0]
    return _result("ls", beta, phi, y)


def recursive_least_squares(
    phi: np.ndarray,
    y: np.ndarray,
    *,
    lam: float = 1.0,
    delta: float = 1e3,
    beta0: np.ndarray | None = None,
) -> IdentificationResult:
    """RLS with forgetting factor (seed §4, docs/algorithms.md §5.2).

    Per sample: e = y - phi^T beta, K = P phi / (lam + phi^T P phi), beta += K e,
    P = (P - K phi^T P) / lam (symmetrised). Start beta = beta0 (default 0), P = delta I.

    Invariant (tested): with lam = 1 the final beta is the ridge solution
    (sum phi phi^T + I/delta)^-1 (sum phi y + beta0/delta), which tends to LS as delta -> inf.

    Args:
        phi: (n, 2) regressors; y: (n,) outputs.
        lam: forgetting factor, 0 < lam <= 1.
        delta: initial covariance scale, > 0.
        beta0: (2,) initial estimate.
    """
    phi, y = _check_data(phi, y)
    if not (0.0 < lam <= 1.0):
        raise ValueError(f"lam must be in (0, 1], got {lam!r}")
    if not (math.isfinite(delta) and delta > 0.0):
        raise ValueError(f"delta must be a finite number > 0, got {delta!r}")
    b0, b1 = (0.0, 0.0) if beta0 is None else (float(beta0[0]), float(beta0[1]))
    # 2x2 symmetric P unrolled: this loop runs over tens of thousands of samples
    pa, pb, pc = float(delta), 0.0, float(delta)  # [[pa, pb], [pb, pc]]
    traj = np.empty((phi.shape[0], 2))
    inv_lam = 1.0 / lam
    for i, ((f0, f1), yi) in enumerate(zip(phi.tolist(), y.tolist())):
        e = yi - (f0 * b0 + f1 * b1)
        g0 = pa * f0 + pb * f1  # P phi
        g1 = pb * f0 + pc * f1
        den = lam + f0 * g0 + f1 * g1
        k0, k1 = g0 / den, g1 / den
        b0 += k0 * e
        b1 += k1 * e
        # P - K (P phi)^T, which is symmetric in exact arithmetic; average the off-diagonal terms
        pa = (pa - k0 * g0) * inv_lam
        pb = (pb - 0.5 * (k0 * g1 + k1 * g0)) * inv_lam
        pc = (pc - k1 * g1) * inv_lam
        traj[i, 0], traj[i, 1] = b0, b1
    return _result("rls", traj[-1].copy(), phi, y, trajectory=traj)


def gradient_gain_bound(phi: np.ndarray, *, dt: float, normalized: bool = False) -> float:
    """Largest gain g with Ts g |phi(k)|^2 < 2 at every sample (docs/algorithms.md §5.2); the normalised law's bound
    uses |phi|^2 / (1 + |phi|^2)."""
    n2 = np.sum(np.asarray(phi, float) ** 2, axis=1)
    if normalized:
        n2 = n2 / (1.0 + n2)
    return float(2.0 / (dt * np.max(n2)))


def gradient_adaptive(
    phi: np.ndarray,
    y: np.ndarray,
    *,
    gain: float,
    dt: float,
    normalized: bool = False,
    beta0: np.ndarray | None = None,
    blowup: float = 1e8,
    raise_on_divergence: bool = False,
) -> IdentificationResult:
    """Gradient adaptive law (seed §4): beta(k) = beta(k-1) + Ts g phi(k) e(k), e(k) = y(k) - phi(k)^T beta(k-1).

    The a-posteriori error is (1 - Ts g |phi(k)|^2) e(k), so 0 < Ts g |phi(k)|^2 < 2 at every sample is
    sufficient for stability (docs/algorithms.md §5.2). The law is not scale invariant; ``normalized=True`` uses
    phi e / (1 + |phi|^2) instead [docs/algorithms.md §5.2, OWN].

    Divergence is reported, never hidden: ``diverged`` is set when the step gain reaches 2 at some sample
    (``violations`` counts them; beta is still reported, but is not trustworthy), or when beta becomes
    non-finite or exceeds ``blowup`` in magnitude (the run stops there and k, tau are NaN).

    Args:
        phi: (n, 2) regressors; y: (n,) outputs [V].
        gain: g > 0.
        dt: sample time Ts [s].
        normalized: use the normalised law.
        beta0: (2,) initial estimate (default 0).
        blowup: |beta| above this counts as exploded.
        raise_on_divergence: raise :class:`~teleop_mj.errors.DivergenceError` instead of flagging.

    Raises:
        DivergenceError: only with ``raise_on_divergence=True``.
    """
    phi, y = _check_data(phi, y)
    for name, value in (("gain", gain), ("dt", dt), ("blowup", blowup)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    n2 = np.sum(phi**2, axis=1)
    step = dt * gain * (n2 / (1.0 + n2) if normalized else n2)
    violations = int(np.count_nonzero(step >= 2.0))
    method = "adaptive_normalized" if normalized else "adaptive"
    b0, b1 = (0.0, 0.0) if beta0 is None else (float(beta0[0]), float(beta0[1]))
    traj = np.full((phi.shape[0], 2), np.nan)
    scale = dt * gain
    exploded_at = -1
    for i, ((f0, f1), yi, nn) in enumerate(zip(phi.tolist(), y.tolist(), n2.tolist())):
        e = yi - (f0 * b0 + f1 * b1)
        c = scale * e / (1.0 + nn) if normalized else scale * e
        b0 += c * f0
        b1 += c * f1
        traj[i, 0], traj[i, 1] = b0, b1
        if not (abs(b0) <= blowup and abs(b1) <= blowup):  # also catches NaN
            exploded_at = i
            break
    reasons = []
    if violations:
        first = int(np.argmax(step >= 2.0))
        reasons.append(
            f"step gain Ts*g*|phi|^2 reached {float(step.max()):.3g} >= 2 at {violations} samples "
            f"(first at sample {first}); gain bound is {gradient_gain_bound(phi, dt=dt, normalized=normalized):.4g}"
        )
    if exploded_at >= 0:
        reasons.append(f"estimates exceeded {blowup:g} or became non-finite at sample {exploded_at}")
        beta = np.array([np.nan, np.nan])
    else:
        beta = traj[-1].copy()
    diverged = bool(reasons)
    if diverged and raise_on_divergence:
        raise DivergenceError(f"{method} law diverged: " + "; ".join(reasons))
    return _result(method, beta, phi, y, trajectory=traj, diverged=diverged, reason="; ".join(reasons),
                   max_step_gain=float(step.max()), violations=violations)


def motor_regressors(
    *,
    t: np.ndarray,
    voltage: np.ndarray,
    position: np.ndarray | None = None,
    velocity: np.ndarray | None = None,
    estimator: str = "rts",
    q: float = 1000.0,
    r: float | None = None,
    p0: float = 0.1,
    cutoff_hz: float | None = 5.0,
    filter_order: int = 2,
    voltage_timing: str = "hold",
    trim_cycles: float = 2.5,
) -> Regressors:
    """Build phi = [domega/dt, omega] and y = V from logged data (docs/algorithms.md §5.2).

    The defaults are the ``consistent`` preset (:data:`PRESETS`); ``**PRESETS["seed"].as_kwargs()`` gives
    the seed's pre-processing.

    With ``position``: omega and domega/dt are the velocity and acceleration states of the §5.1 Kalman
    ``estimator`` (``"kf"`` time-varying filter, as the seed; ``"kf_ss"``; ``"rts"`` smoother) with
    parameters q, r, p0; ``r=None`` takes R = step^2/12, the variance of a uniform quantisation error, with
    step = :func:`encoder_resolution` of the position. With ``velocity`` (and no position):
    omega = velocity, domega/dt its central difference (``numpy.gradient``).

    ``voltage_timing``: ``"sample"`` pairs V(k) with the regressors of sample k (the seed). ``"hold"``
    treats V(k) as held over [t_k, t_k+1) (a zero-order hold, as a drive applies it) and pairs
    y(k) = (V(k-1) + V(k)) / 2, the mean of V over [t_k - Ts/2, t_k + Ts/2), with the zero-lag (smoothed or
    central-difference) regressors at t_k; y(0) = V(0). On exact zero-order-hold data the LS estimate is
    then right to ~4e-5, where either single sample, half a sample early or late, is off by 0.7 % in tau and
    0.35 % in k (measured at Ts = 2 ms, tau = 0.27 s; the error grows with Ts/tau).

    ``cutoff_hz``: if set, V, omega and domega/dt all go through the same zero-phase Butterworth low-pass
    (``scipy.signal.filtfilt`` of order ``filter_order``), which keeps V = phi beta exact for the true
    signals (the filter is linear and time-invariant) while removing the noise and the steps' edges.
    The relation does not hold near the ends, where the filter (``filtfilt`` pads by odd extension) and
    the smoother (from its prior) start up: ``trim_cycles / cutoff_hz`` seconds are dropped at each end
    (at most a quarter of the log each; none without a cutoff). On exact zero-order-hold data this takes
    the LS error in tau from ~1e-3 to ~4e-5 (5 Hz, 500 Hz sampling).

    Caution: the Kalman filter's estimates are low-passed (about (q/r)^(1/6) rad/s), V is not; with the
    seed's q = 1000, r = 1 that lag biases k upwards (see docs/motor_identification.md).

    Args:
        t: (n,) time [s], uniform.
        voltage: (n,) V [V].
        position: (n,) angle [rad] (or any unit; k is then in unit/s/V).
        velocity: (n,) angular velocity [rad/s].
    Raises:
        ValueError: neither or both of position/velocity, an unknown estimator or timing, a bad cutoff, a
            position that never changes with ``r=None``.
    """
    t = np.asarray(t, float)
    voltage = np.asarray(voltage, float)
    if (position is None) == (velocity is None):
        raise ValueError("give exactly one of position and velocity")
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"t must be 1-D with at least 3 samples, got shape {t.shape}")
    if voltage_timing not in VOLTAGE_TIMINGS:
        raise ValueError(f"unknown voltage_timing {voltage_timing!r}; expected one of {', '.join(VOLTAGE_TIMINGS)}")
    dt = float(np.median(np.diff(t)))
    if position is not None:
        if estimator not in REGRESSOR_ESTIMATORS:
            raise ValueError(f"unknown estimator {estimator!r}; expected one of {', '.join(REGRESSOR_ESTIMATORS)}")
        position = np.asarray(position, float)
        r_note = ""
        if r is None:
            step = encoder_resolution(position)
            r = step * step / 12.0
            if not (math.isfinite(r) and r >= 1e-300):
                raise ValueError(f"the position's quantisation step {step:.3g} gives R = step^2/12 = {r:.3g}, "
                                 "out of range; pass r")
            r_note = f" = step^2/12, step {step:.6g}"
        model = estimation.ConstantAccelerationModel(dt=dt, q=q, r=r, p0=p0)
        fn = {"kf": estimation.kalman_filter, "kf_ss": estimation.steady_state_filter,
              "rts": estimation.rts_smoother}[estimator]
        x = fn(position, model)
        omega, domega = x[:, 1], x[:, 2]
        desc = f"position -> {estimator} (q={q:g}, r={r:.4g}{r_note}, p0={p0:g})"
    else:
        omega = np.asarray(velocity, float)
        domega = np.gradient(omega, dt)
        desc = "velocity -> central difference"
        r = math.nan
    if voltage_timing == "hold":
        # V(k) acts on [t_k, t_k+1): its mean over [t_k - Ts/2, t_k + Ts/2) matches the zero-lag estimates at t_k
        y = voltage.copy()
        y[1:] = 0.5 * (voltage[1:] + voltage[:-1])
        desc += "; V as a zero-order hold, (V(k-1)+V(k))/2"
    else:
        y = voltage.copy()
        desc += "; V(k)"
    if cutoff_hz is not None:
        nyquist = 0.5 / dt
        if not (0.0 < cutoff_hz < nyquist):
            raise ValueError(f"cutoff_hz must be in (0, {nyquist:g}) Hz, got {cutoff_hz!r}")
        b, a = scipy.signal.butter(filter_order, cutoff_hz, fs=1.0 / dt)
        omega, domega, y = (scipy.signal.filtfilt(b, a, s) for s in (omega, domega, y))
        desc += f"; V and regressors zero-phase Butterworth({filter_order}) at {cutoff_hz:g} Hz"
    if not (math.isfinite(trim_cycles) and trim_cycles >= 0.0):
        raise ValueError(f"trim_cycles must be a finite number >= 0, got {trim_cycles!r}")
    trim = 0
    if cutoff_hz is not None and trim_cycles > 0.0:
        trim = min(int(round(trim_cycles / cutoff_hz / dt)), t.size // 4)
        desc += f"; {trim} samples ({trim * dt:.3g} s) dropped at each end"
    keep = slice(trim, t.size - trim)
    phi = np.column_stack([domega, omega])
    return Regressors(t=t[keep], dt=dt, phi=phi[keep], y=y[keep], description=desc, r=float(r), trimmed=trim)


def simulate_motor_velocity(*, k: float, tau: float, voltage: np.ndarray, dt: float, omega0: float = 0.0) -> np.ndarray:
    """Velocity response of tau dw/dt + w = k V to a zero-order-held V (exact discretisation), (n,).

    w(i+1) = a w(i) + k (1 - a) V(i), a = exp(-dt/tau). Useful to validate an estimate by output error.
    """
    if not (math.isfinite(tau) and tau > 0.0 and math.isfinite(k)):
        raise ValueError(f"need finite k and tau > 0, got k={k!r}, tau={tau!r}")
    a = math.exp(-dt / tau)
    v = np.asarray(voltage, float)
    w = np.empty_like(v)
    w[0] = omega0
    w[1:] = scipy.signal.lfilter([k * (1.0 - a)], [1.0, -a], v[:-1], zi=[a * omega0])[0]
    return w
