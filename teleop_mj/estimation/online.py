"""The in-loop (causal, recursive) estimators as compiled step kernels: written once, used by the loop's
sensors (:func:`teleop_mj.core.sensors.measure`) and by :func:`~teleop_mj.estimation.estimators.make_estimator`.

Each kernel advances one estimator by one sample: ``step(par, s, y, predictor) -> (position, velocity,
acceleration)`` with ``par`` its parameters (float64, fixed for a run: :func:`parameters`), ``s`` its state
(float64, updated in place: :func:`initial_state`), ``y`` the measured position of sample k [m or rad] and
``predictor`` 1 for the a-priori estimate x(k|k-1) (what was known before y(k): a one-sample
computational delay), 0 for the filter x(k|k). Constant-acceleration model and its notation:
docs/algorithms.md §5.1 (seed §3).

* :func:`kalman_step`, time-varying Kalman: ``par = (dt, r, q, dt^2/2, dt^3/6, dt^2/2, dt, p0)``,
  ``s = (x0, x1, x2, p00, p01, p02, p11, p12, p22)``: the prior x(k|k-1) and the upper triangle of
  P(k|k-1). Measurement update in Joseph form, then time update.
* :func:`steady_state_step`, steady-state Kalman (gain K_inf from the DARE,
  :func:`~teleop_mj.estimation.estimators.steady_state_gain`): ``par = (dt, dt^2/2, k0, k1, k2)``,
  ``s = (x0, x1, x2)``, the prior x(k|k-1)::

      x(k|k) = x(k|k-1) + K_inf (y_k - x_0(k|k-1)),   x(k+1|k) = A x(k|k)

* :func:`difference_step`, the seed's backward differences with an optional first-order low-pass (seed §3,
  Fig. 7): ``par = (alpha, 1 - alpha, 1/dt)`` (alpha = exp(-2 pi f_c dt), 0 without a filter),
  ``s = (y, v, a)`` of sample k-1; ``predictor`` is ignored::

      v(k) = alpha v(k-1) + (1 - alpha) (y(k) - y(k-1)) / dt,   a(k) likewise from v; position y(k)

The batch forms of :mod:`~teleop_mj.estimation.estimators` (``filter_pass`` over filterpy, ``kalman_predictor``,
the LTI ``dlsim`` steady state, ``euler_lpf`` over ``lfilter``) are written independently; the tests compare
these kernels with them.
"""
from __future__ import annotations

import numpy as np
from numba import types

from teleop_mj.jit import F8, njit

__all__ = ["KINDS", "STATE_SIZE", "kalman_step", "steady_state_step", "difference_step", "step_of",
           "parameters", "initial_state"]

#: The estimator kinds of the kernels (``sensors.*.estimator.type`` without ``ideal``).
KINDS = ("difference", "kf", "kf_ss", "kp", "kp_ss")
#: State entries of each kernel.
STATE_SIZE = {"difference": 3, "kf": 9, "kp": 9, "kf_ss": 3, "kp_ss": 3}

_STEP = types.UniTuple(types.float64, 3)(F8, F8, types.float64, types.int64)


@njit(_STEP)
def kalman_step(par, s, y, predictor):
    """One sample of the time-varying Kalman filter (predictor == 0) or predictor (1); see the module doc."""
    t, r, q, h, b0, b1, b2 = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
    x0, x1, x2 = s[0], s[1], s[2]
    p00, p01, p02, p11, p12, p22 = s[3], s[4], s[5], s[6], s[7], s[8]
    # S = C P C^T + R, K = P C^T / S
    sv = p00 + r
    k0, k1, k2 = p00 / sv, p01 / sv, p02 / sv
    e = y - x0
    u0, u1, u2 = x0 + k0 * e, x1 + k1 * e, x2 + k2 * e
    # Joseph form (I-KC)P(I-KC)^T + K R K^T, expanded: P_ij - K_i P_0j - K_j P_0i + K_i K_j S (rather than
    # P - K S K^T: it matches filterpy's Joseph update to rounding and keeps P symmetric positive)
    m00 = p00 - 2.0 * k0 * p00 + k0 * k0 * sv
    m01 = p01 - k0 * p01 - k1 * p00 + k0 * k1 * sv
    m02 = p02 - k0 * p02 - k2 * p00 + k0 * k2 * sv
    m11 = p11 - 2.0 * k1 * p01 + k1 * k1 * sv
    m12 = p12 - k1 * p02 - k2 * p01 + k1 * k2 * sv
    m22 = p22 - 2.0 * k2 * p02 + k2 * k2 * sv
    # time update x = A x, P = A P A^T + q b b^T
    s[0] = u0 + t * u1 + h * u2
    s[1] = u1 + t * u2
    s[2] = u2
    r00 = m00 + t * m01 + h * m02
    r01 = m01 + t * m11 + h * m12
    r02 = m02 + t * m12 + h * m22
    r11 = m11 + t * m12
    r12 = m12 + t * m22
    s[3] = r00 + t * r01 + h * r02 + q * b0 * b0
    s[4] = r01 + t * r02 + q * b0 * b1
    s[5] = r02 + q * b0 * b2
    s[6] = r11 + t * r12 + q * b1 * b1
    s[7] = r12 + q * b1 * b2
    s[8] = m22 + q * b2 * b2
    if predictor:
        return x0, x1, x2
    return u0, u1, u2


@njit(_STEP)
def steady_state_step(par, s, y, predictor):
    """One sample of the steady-state Kalman filter (predictor == 0) or predictor (1); see the module doc."""
    t, h, k0, k1, k2 = par[0], par[1], par[2], par[3], par[4]
    p0, p1, p2 = s[0], s[1], s[2]
    e = y - p0
    u0 = p0 + k0 * e
    u1 = p1 + k1 * e
    u2 = p2 + k2 * e
    s[0] = u0 + t * u1 + h * u2
    s[1] = u1 + t * u2
    s[2] = u2
    if predictor:
        return p0, p1, p2
    return u0, u1, u2


@njit(_STEP)
def difference_step(par, s, y, predictor):
    """One sample of the backward differences with the optional low-pass; see the module doc."""
    alpha, beta, inv_dt = par[0], par[1], par[2]
    v = alpha * s[1] + beta * (y - s[0]) * inv_dt
    a = alpha * s[2] + beta * (v - s[1]) * inv_dt
    s[0], s[1], s[2] = y, v, a
    return y, v, a


def step_of(kind: str):
    """The kernel of ``kind`` (one of :data:`KINDS`) and its ``predictor`` flag."""
    if kind == "difference":
        return difference_step, 0
    if kind in ("kf", "kp"):
        return kalman_step, int(kind == "kp")
    if kind in ("kf_ss", "kp_ss"):
        return steady_state_step, int(kind == "kp_ss")
    raise ValueError(f"unknown estimator kind {kind!r}; expected one of {', '.join(KINDS)}")


def parameters(kind: str, *, dt: float, q: float = 1000.0, r: float = 1.0, p0: float = 0.1,
               cutoff_hz: float | None = None) -> np.ndarray:
    """The kernel parameters ``par`` of ``kind`` (float64 vector, layouts in the module docstring).

    Args:
        dt: sample time [s]; q, r, p0: the Kalman model's jerk intensity, measurement variance and prior
            covariance scale (docs/algorithms.md §5.1); cutoff_hz: the difference form's low-pass [Hz]
            (None: raw differences).

    Raises:
        ValueError: unknown ``kind``, or a number that is not finite and positive (the message names it).
    """
    # imported here: estimators (the models, and make_estimator over these kernels) imports this module
    from teleop_mj.estimation.estimators import (ConstantAccelerationModel, _positive, lowpass_coefficient,
                                                 steady_state_gain)

    if kind == "difference":
        dt = _positive("dt", dt)
        alpha = 0.0 if cutoff_hz is None else lowpass_coefficient(dt=dt, cutoff_hz=cutoff_hz)
        return np.array([alpha, 1.0 - alpha, 1.0 / dt])
    if kind in ("kf", "kp"):
        m = ConstantAccelerationModel(dt=dt, q=q, r=r, p0=p0)  # validates
        h = 0.5 * m.dt * m.dt
        return np.array([m.dt, m.r, m.q, h, m.dt**3 / 6.0, h, m.dt, m.p0])
    if kind in ("kf_ss", "kp_ss"):
        m = ConstantAccelerationModel(dt=dt, q=q, r=r)
        k0, k1, k2 = (float(g) for g in steady_state_gain(m).gain)
        return np.array([m.dt, 0.5 * m.dt * m.dt, k0, k1, k2])
    raise ValueError(f"unknown estimator kind {kind!r}; expected one of {', '.join(KINDS)}")


def initial_state(kind: str, par: np.ndarray, y0: float, out: np.ndarray | None = None) -> np.ndarray:
    """The state before sample 0 from the first measurement y0, written into ``out`` (or a new array).

    Kalman forms: the prior (x(0|-1), P(0|-1)) = ([y0, 0, 0], p0 I) (docs/algorithms.md §5.1); difference:
    y(-1) = y0 and zero filter states (so v(0) = a(0) = 0).
    """
    s = np.zeros(STATE_SIZE[kind]) if out is None else out
    s[:] = 0.0
    s[0] = float(y0)
    if kind in ("kf", "kp"):
        s[3] = s[6] = s[8] = par[7]
    return s
