"""Velocity and acceleration estimation from sampled positions (docs/algorithms.md §5.1, seed §3).

The model is the seed's constant-acceleration ("white jerk") model, state ``x = [p, v, a]``:

.. math::

    x_{k+1} = A_d x_k + B_d w_k,\\quad y_k = C x_k + v_k,\\quad
    A_d = \\begin{bmatrix}1&T_s&T_s^2/2\\\\0&1&T_s\\\\0&0&1\\end{bmatrix},\\
    B_d = [T_s^3/6,\\ T_s^2/2,\\ T_s]^T,\\ C=[1\\ 0\\ 0],\\ Q = q B_d B_d^T,\\ R = r.

Defaults (seed §3): ``q = 1000``, ``r = 1``, ``P0 = 0.1 I``, ``x0 = [y0, 0, 0]``. Following docs/algorithms.md §5.1, ``(x0, P0)``
is the *prior* ``(x(0|-1), P(0|-1))``: the first measurement is used at k = 0.

Two families live here:

* **Offline batch functions** over a position array ``y`` of shape (n,), each returning an (n, 3) array of
  ``[position, velocity, acceleration]`` rows aligned with the samples: :func:`kalman_filter` (x(k|k)),
  :func:`kalman_predictor` (x(k|k-1)), :func:`steady_state_filter`, :func:`steady_state_predictor`,
  :func:`rts_smoother` (x(k|n)) and the seed's baseline :func:`euler_lpf`. :func:`filter_pass` returns the
  full forward pass (means, covariances, gains) and :func:`steady_state_gain` the DARE solution.
* **Causal in-loop estimators** for the control loop (:class:`KalmanFilterEstimator`,
  :class:`KalmanPredictorEstimator`, :class:`SteadyStateFilterEstimator`,
  :class:`SteadyStatePredictorEstimator`, :class:`BackwardDifference`), built by :func:`make_estimator`.
  ``reset(y0)`` then ``update(y) -> (position, velocity, acceleration)`` (plain floats) once per sample;
  each wraps a compiled step kernel of :mod:`~teleop_mj.estimation.online`, the one form of these
  recursions, which the loop's sensors call too. Filters return x(k|k); predictors return the a-priori
  estimate x(k|k-1), i.e. what was known *before* y(k) arrived (a one-sample computational delay); y(k)
  only affects the next call.

Caution (docs/algorithms.md §5.1): with ``r = 1`` and positions in rad or m the filter bandwidth is about
``(q/r)**(1/6)`` rad/s (~0.5 Hz at the defaults): heavy smoothing. Scale ``r`` to the real sensor noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.linalg
import scipy.signal
from filterpy.kalman import KalmanFilter
from filterpy.kalman import rts_smoother as _filterpy_rts

from teleop_mj.estimation import online

__all__ = [
    "ConstantAccelerationModel",
    "SteadyStateGain",
    "FilterPass",
    "steady_state_gain",
    "filter_pass",
    "kalman_filter",
    "kalman_predictor",
    "steady_state_filter",
    "steady_state_predictor",
    "rts_smoother",
    "rts_smooth_pass",
    "euler_lpf",
    "lowpass_coefficient",
    "Estimator",
    "KalmanFilterEstimator",
    "KalmanPredictorEstimator",
    "SteadyStateFilterEstimator",
    "SteadyStatePredictorEstimator",
    "BackwardDifference",
    "ESTIMATOR_KINDS",
    "make_estimator",
]


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class ConstantAccelerationModel:
    """The seed's constant-acceleration model (docs/algorithms.md §5.1).

    Args:
        dt: sample time T_s [s].
        q: jerk noise intensity; ``Q = q B_d B_d^T`` [(unit/s^3)^2].
        r: position measurement noise variance R [unit^2].
        p0: initial covariance scale, ``P(0|-1) = p0 I``.

    Raises:
        ValueError: a parameter is not finite and positive (the message names it).
    """

    dt: float
    q: float = 1000.0
    r: float = 1.0
    p0: float = 0.1

    def __post_init__(self) -> None:
        for name in ("dt", "q", "r", "p0"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))

    @property
    def A(self) -> np.ndarray:
        """(3, 3) transition matrix A_d = exp(A_c T_s)."""
        t = self.dt
        return np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])

    @property
    def B(self) -> np.ndarray:
        """(3, 1) jerk input matrix B_d = [T^3/6, T^2/2, T]^T (seed §3)."""
        t = self.dt
        return np.array([[t**3 / 6.0], [0.5 * t * t], [t]])

    @property
    def C(self) -> np.ndarray:
        """(1, 3) output matrix [1, 0, 0]."""
        return np.array([[1.0, 0.0, 0.0]])

    @property
    def Q(self) -> np.ndarray:
        """(3, 3) process noise q B_d B_d^T (rank 1)."""
        b = self.B
        return self.q * (b @ b.T)

    @property
    def R(self) -> np.ndarray:
        """(1, 1) measurement noise variance."""
        return np.array([[self.r]])

    @property
    def P0(self) -> np.ndarray:
        """(3, 3) prior covariance p0 I."""
        return self.p0 * np.eye(3)

    def x0(self, y0: float) -> np.ndarray:
        """(3,) prior mean [y0, 0, 0] (seed §3)."""
        return np.array([float(y0), 0.0, 0.0])


@dataclass(frozen=True)
class SteadyStateGain:
    """Steady-state Kalman quantities (docs/algorithms.md §5.1).

    Attributes:
        gain: (3,) filter gain K_inf = P C^T (C P C^T + R)^-1.
        predictor_gain: (3,) predictor gain A K_inf.
        P_prior: (3, 3) stabilising DARE solution, the a-priori covariance P(k|k-1).
        P_post: (3, 3) a-posteriori covariance (I - K C) P_prior.
        spectral_radius: rho((I - K_inf C) A), < 1 for a stable filter.
    """

    gain: np.ndarray
    predictor_gain: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray
    spectral_radius: float


def steady_state_gain(model: ConstantAccelerationModel) -> SteadyStateGain:
    """Solve the predictor DARE by duality: ``solve_discrete_are(A.T, C.T, Q, R)`` (docs/algorithms.md §5.1).

    Reference at T_s = 1 ms, q = 1000, R = 1: K_inf = [0.0063046, 0.0199369, 0.0315229].
    """
    A, C, Q, R = model.A, model.C, model.Q, model.R
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + R
    # K = P C^T S^-1, with a solve rather than an inverse
    K = np.linalg.solve(S, (P @ C.T).T).T
    P_post = (np.eye(3) - K @ C) @ P
    rho = float(np.max(np.abs(np.linalg.eigvals((np.eye(3) - K @ C) @ A))))
    return SteadyStateGain(
        gain=K[:, 0].copy(),
        predictor_gain=(A @ K)[:, 0].copy(),
        P_prior=P,
        P_post=0.5 * (P_post + P_post.T),
        spectral_radius=rho,
    )


def _as_positions(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or y.size < 1:
        raise ValueError(f"y must be a non-empty 1-D array, got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("y contains NaN or inf")
    return y


@dataclass(frozen=True)
class FilterPass:
    """A forward time-varying Kalman pass (what the RTS smoother needs).

    Attributes:
        x_post: (n, 3) x(k|k).
        P_post: (n, 3, 3) P(k|k).
        x_prior: (n, 3) x(k|k-1); row 0 is the prior x0.
        P_prior: (n, 3, 3) P(k|k-1).
        gain: (n, 3) K_k.
    """

    x_post: np.ndarray
    P_post: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    gain: np.ndarray = field(repr=False)


def filter_pass(y: np.ndarray, model: ConstantAccelerationModel) -> FilterPass:
    """Run filterpy's ``KalmanFilter`` (Joseph-form update) over ``y`` (n,).

    Per sample k (docs/algorithms.md §5.1): S = C P C^T + R, K = P C^T S^-1, x(k|k) = x(k|k-1) + K (y_k - C x(k|k-1)),
    P(k|k) = (I-KC) P (I-KC)^T + K R K^T; then x(k+1|k) = A x(k|k), P(k+1|k) = A P(k|k) A^T + Q.
    """
    y = _as_positions(y)
    n = y.size
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F, kf.H, kf.Q, kf.R = model.A, model.C, model.Q, model.R
    kf.x = model.x0(y[0]).reshape(3, 1)
    kf.P = model.P0
    x_post = np.empty((n, 3))
    P_post = np.empty((n, 3, 3))
    x_prior = np.empty((n, 3))
    P_prior = np.empty((n, 3, 3))
    gain = np.empty((n, 3))
    z = np.empty((1, 1))
    for k in range(n):
        x_prior[k] = kf.x[:, 0]
        P_prior[k] = kf.P
        z[0, 0] = y[k]
        kf.update(z)  # filterpy 2.0 uses the Joseph form here (checked in kalman_filter.py)
        x_post[k] = kf.x[:, 0]
        P_post[k] = kf.P
        gain[k] = kf.K[:, 0]
        kf.predict()
    return FilterPass(x_post=x_post, P_post=P_post, x_prior=x_prior, P_prior=P_prior, gain=gain)


def kalman_filter(y: np.ndarray, model: ConstantAccelerationModel) -> np.ndarray:
    """Time-varying Kalman filter estimates x(k|k), shape (n, 3) (docs/algorithms.md §5.1)."""
    return filter_pass(y, model).x_post


def kalman_predictor(y: np.ndarray, model: ConstantAccelerationModel) -> np.ndarray:
    """Time-varying one-step predictor, row k = x(k|k-1) (uses y up to k-1), shape (n, 3).

    Written in the predictor form of docs/algorithms.md §5.1 (independent of :func:`filter_pass`, so that the
    invariant x(k+1|k) = A x(k|k) is a real check):
    K̄_k = A P C^T S^-1, x(k+1|k) = A x(k|k-1) + K̄_k (y_k - C x(k|k-1)),
    P(k+1|k) = A P A^T - K̄_k S K̄_k^T + Q.
    """
    y = _as_positions(y)
    A, C, Q, r = model.A, model.C, model.Q, model.r
    x = model.x0(y[0])
    P = model.P0
    out = np.empty((y.size, 3))
    for k in range(y.size):
        out[k] = x
        S = P[0, 0] + r
        kbar = (A @ P[:, 0]) / S
        x = A @ x + kbar * (y[k] - x[0])
        P = A @ P @ A.T - S * np.outer(kbar, kbar) + Q
        P = 0.5 * (P + P.T)
    return out


def _steady_state_priors(y: np.ndarray, model: ConstantAccelerationModel, ss: SteadyStateGain) -> np.ndarray:
    # The steady-state predictor is an LTI system driven by y:
    # x(k+1|k) = (A - K̄ C) x(k|k-1) + K̄ y_k, with x(0|-1) = [y0, 0, 0].
    A, C = model.A, model.C
    kbar = ss.predictor_gain.reshape(3, 1)
    system = scipy.signal.StateSpace(A - kbar @ C, kbar, np.eye(3), np.zeros((3, 1)), dt=model.dt)
    _, xs, _ = scipy.signal.dlsim(system, y.reshape(-1, 1), x0=model.x0(y[0]))
    return np.asarray(xs).reshape(y.size, 3)


def steady_state_filter(y: np.ndarray, model: ConstantAccelerationModel) -> np.ndarray:
    """Steady-state filter x(k|k) = A x(k-1|k-1) + K_inf (y_k - C A x(k-1|k-1)), shape (n, 3) (docs/algorithms.md §5.1)."""
    y = _as_positions(y)
    ss = steady_state_gain(model)
    priors = _steady_state_priors(y, model, ss)
    return priors + np.outer(y - priors[:, 0], ss.gain)


def steady_state_predictor(y: np.ndarray, model: ConstantAccelerationModel) -> np.ndarray:
    """Steady-state predictor, row k = x(k|k-1) with gain A K_inf, shape (n, 3) (docs/algorithms.md §5.1)."""
    y = _as_positions(y)
    return _steady_state_priors(y, model, steady_state_gain(model))


def rts_smooth_pass(fp: FilterPass, model: ConstantAccelerationModel) -> tuple[np.ndarray, np.ndarray]:
    """RTS smoother over a forward pass; returns x(k|n) (n, 3) and P(k|n) (n, 3, 3).

    For k = n-2..0 (docs/algorithms.md §5.1, Rauch-Tung-Striebel 1965):
    G_k = P(k|k) A^T P(k+1|k)^-1, x(k|n) = x(k|k) + G_k (x(k+1|n) - x(k+1|k)),
    P(k|n) = P(k|k) + G_k (P(k+1|n) - P(k+1|k)) G_k^T.
    filterpy 2.0's ``rts_smoother`` has the G_k^T factor (the public MATLAB code omits it); the test suite
    checks it against an independent implementation.
    """
    n = fp.x_post.shape[0]
    Fs = np.broadcast_to(model.A, (n, 3, 3))
    Qs = np.broadcast_to(model.Q, (n, 3, 3))
    xs, Ps, _, _ = _filterpy_rts(fp.x_post, fp.P_post, Fs, Qs)
    return xs, Ps


def rts_smoother(y: np.ndarray, model: ConstantAccelerationModel) -> np.ndarray:
    """RTS (fixed-interval) smoother estimates x(k|n), shape (n, 3). Offline: uses all of y."""
    return rts_smooth_pass(filter_pass(y, model), model)[0]


def lowpass_coefficient(*, dt: float, cutoff_hz: float) -> float:
    """Pole a = exp(-2 pi f_c T_s) of the first-order low-pass y(k) = a y(k-1) + (1-a) u(k).

    The pole is matched to the continuous 1/(s/w_c + 1) (unit DC gain).
    """
    dt = _positive("dt", dt)
    cutoff_hz = _positive("cutoff_hz", cutoff_hz)
    return math.exp(-2.0 * math.pi * cutoff_hz * dt)


def euler_lpf(y: np.ndarray, *, dt: float, cutoff_hz: float | None = 5.0) -> np.ndarray:
    """The seed's baseline: backward differences with a first-order low-pass (seed §3, Fig. 7), (n, 3).

    v(k) = LPF[(y(k) - y(k-1)) / T_s], a(k) = LPF[(v(k) - v(k-1)) / T_s], with y(-1) = y(0) and zero
    filter state, so v(0) = a(0) = 0. Position is y itself. ``cutoff_hz=None`` disables the filter.
    Equal to running :class:`BackwardDifference` sample by sample.
    """
    y = _as_positions(y)
    dt = _positive("dt", dt)
    dy = np.diff(y, prepend=y[0]) / dt
    if cutoff_hz is None:
        v = dy
        a = np.diff(v, prepend=v[0]) / dt
    else:
        alpha = lowpass_coefficient(dt=dt, cutoff_hz=cutoff_hz)
        b, den = [1.0 - alpha], [1.0, -alpha]
        v = scipy.signal.lfilter(b, den, dy)
        a = scipy.signal.lfilter(b, den, np.diff(v, prepend=v[0]) / dt)
    return np.column_stack([y, v, a])


# --------------------------------------------------------------------------------------------------
# Causal in-loop estimators: thin stateful wrappers of the compiled step kernels of
# :mod:`teleop_mj.estimation.online` (the same kernels the loop's sensors call).
# --------------------------------------------------------------------------------------------------


@runtime_checkable
class Estimator(Protocol):
    """The in-loop interface: ``reset(y0)`` once, then ``update(y)`` once per sample."""

    def reset(self, y0: float) -> None:
        """Restart from the prior x = [y0, 0, 0] (and P = p0 I for the time-varying forms)."""

    def update(self, y: float) -> tuple[float, float, float]:
        """Take the measurement y(k) [unit]; return (position, velocity, acceleration) at sample k."""


class _Online:
    """One in-loop estimator: a kernel of :mod:`~teleop_mj.estimation.online`, its parameters and state.

    ``update`` is one call of the compiled kernel (0.5-0.8 µs from Python, mostly numba's dispatch).
    """

    __slots__ = ("kind", "dt", "_par", "_s", "_step", "_predictor")

    def __init__(self, kind: str, par: np.ndarray, dt: float) -> None:
        self.kind = kind
        self.dt = dt
        self._par = par
        self._step, self._predictor = online.step_of(kind)
        self._s = np.zeros(online.STATE_SIZE[kind])
        self.reset(0.0)

    def reset(self, y0: float) -> None:
        online.initial_state(self.kind, self._par, y0, self._s)

    def update(self, y: float) -> tuple[float, float, float]:
        return self._step(self._par, self._s, float(y), self._predictor)


class KalmanFilterEstimator(_Online):
    """Causal time-varying Kalman filter; ``update(y_k)`` returns x(k|k) (docs/algorithms.md §5.1).

    Args:
        dt: sample time [s]; q, r, p0: as in :class:`ConstantAccelerationModel`.
    """

    __slots__ = ()

    def __init__(self, *, dt: float, q: float = 1000.0, r: float = 1.0, p0: float = 0.1) -> None:
        par = online.parameters("kf", dt=dt, q=q, r=r, p0=p0)
        super().__init__("kf", par, float(par[0]))


class KalmanPredictorEstimator(_Online):
    """Causal time-varying one-step predictor; ``update(y_k)`` returns the a-priori x(k|k-1).

    y_k is used for the next call's estimate x(k+1|k) = A x(k|k) (docs/algorithms.md §5.1 predictor form). The first
    call after ``reset(y0)`` returns the prior [y0, 0, 0].
    """

    __slots__ = ()

    def __init__(self, *, dt: float, q: float = 1000.0, r: float = 1.0, p0: float = 0.1) -> None:
        par = online.parameters("kp", dt=dt, q=q, r=r, p0=p0)
        super().__init__("kp", par, float(par[0]))


class _SteadyStateKalman(_Online):
    __slots__ = ("gain",)

    def __init__(self, kind: str, *, dt: float, q: float, r: float) -> None:
        par = online.parameters(kind, dt=dt, q=q, r=r)
        #: (k0, k1, k2), the steady-state filter gain K_inf
        self.gain = tuple(float(g) for g in par[2:5])
        super().__init__(kind, par, float(par[0]))


class SteadyStateFilterEstimator(_SteadyStateKalman):
    """Causal steady-state filter x(k|k) = x(k|k-1) + K_inf (y_k - x_0(k|k-1)), x(k+1|k) = A x(k|k).

    Args:
        dt: sample time [s]; q, r: as in :class:`ConstantAccelerationModel` (P0 plays no role).
    """

    __slots__ = ()

    def __init__(self, *, dt: float, q: float = 1000.0, r: float = 1.0) -> None:
        super().__init__("kf_ss", dt=dt, q=q, r=r)


class SteadyStatePredictorEstimator(_SteadyStateKalman):
    """Causal steady-state predictor; ``update(y_k)`` returns the a-priori x(k|k-1), then advances.

    x(k+1|k) = A x(k|k-1) + A K_inf (y_k - x_0(k|k-1)) (docs/algorithms.md §5.1).
    """

    __slots__ = ()

    def __init__(self, *, dt: float, q: float = 1000.0, r: float = 1.0) -> None:
        super().__init__("kp_ss", dt=dt, q=q, r=r)


class BackwardDifference(_Online):
    """Backward differences with an optional first-order low-pass (the seed's Euler baseline).

    v(k) = LPF[(y(k) - y(k-1)) / dt], a(k) = LPF[(v(k) - v(k-1)) / dt]; position is y(k) unfiltered.
    After ``reset(y0)``: y(-1) = y0, v(-1) = 0, filter states 0.

    Args:
        dt: sample time [s].
        cutoff_hz: low-pass cutoff [Hz] (pole exp(-2 pi f_c dt)); None for raw differences.
    """

    __slots__ = ("cutoff_hz",)

    def __init__(self, dt: float, cutoff_hz: float | None = None) -> None:
        dt = _positive("dt", dt)
        self.cutoff_hz = None if cutoff_hz is None else _positive("cutoff_hz", cutoff_hz)
        super().__init__("difference", online.parameters("difference", dt=dt, cutoff_hz=self.cutoff_hz), dt)


#: Kinds accepted by :func:`make_estimator`.
ESTIMATOR_KINDS = online.KINDS


def make_estimator(
    kind: str,
    *,
    dt: float,
    q: float = 1000.0,
    r: float = 1.0,
    p0: float = 0.1,
    cutoff_hz: float | None = None,
) -> Estimator:
    """Build an in-loop estimator.

    Args:
        kind: ``"difference"`` (:class:`BackwardDifference`), ``"kf"`` (time-varying filter, x(k|k)),
            ``"kf_ss"`` (steady-state filter, x(k|k)), ``"kp"`` (time-varying predictor, x(k|k-1)),
            ``"kp_ss"`` (steady-state predictor, x(k|k-1)).
        dt: sample time [s].
        q, r, p0: Kalman model parameters (ignored by ``"difference"``; ``p0`` also by the steady-state kinds).
        cutoff_hz: low-pass cutoff [Hz] for ``"difference"`` only; None = unfiltered.

    Returns:
        An object with ``reset(y0: float) -> None`` and ``update(y: float) -> (pos, vel, acc)``. It starts
        as if ``reset(0.0)`` had been called; call ``reset(y0)`` with the first measurement.

    Raises:
        ValueError: unknown ``kind`` (named in the message), invalid numbers, or ``cutoff_hz`` given for a
            Kalman kind (it would be silently unused).
    """
    if kind == "difference":
        return BackwardDifference(dt, cutoff_hz)
    if kind not in ESTIMATOR_KINDS:
        raise ValueError(f"unknown estimator kind {kind!r}; expected one of {', '.join(ESTIMATOR_KINDS)}")
    if cutoff_hz is not None:
        raise ValueError(f"cutoff_hz={cutoff_hz!r} applies only to kind 'difference', not {kind!r}")
    if kind == "kf":
        return KalmanFilterEstimator(dt=dt, q=q, r=r, p0=p0)
    if kind == "kp":
        return KalmanPredictorEstimator(dt=dt, q=q, r=r, p0=p0)
    _positive("p0", p0)
    if kind == "kf_ss":
        return SteadyStateFilterEstimator(dt=dt, q=q, r=r)
    return SteadyStatePredictorEstimator(dt=dt, q=q, r=r)
