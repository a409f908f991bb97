"""Measurement models: what each side's controller sees of its own device, as one compiled law.

Position: true position + Gaussian noise (std ``position_noise`` [m]), then encoder quantisation to
``position_resolution`` [m] (round to nearest). Force: true force + Gaussian noise (``force_noise`` [N]).
Velocity and acceleration: from the side's in-loop estimator (backward ``difference`` with an optional
low-pass, the time-varying Kalman filter ``kf`` / predictor ``kp``, their steady-state forms ``kf_ss`` /
``kp_ss``: docs/algorithms.md §5.1), or ``ideal`` (MuJoCo's joint velocity; acceleration by backward
difference of it, because the acceleration of the current sample is not known before the force is applied).

The force at the slave is the wall force MuJoCo applied over the previous sample: a force sensor sampled
at k reads what the constraint produced over [k-1, k) (MuJoCo computes the constraint force of [k, k+1)
only inside the step that uses tau(k)).

Noise is drawn for the whole run before the loop from the side's own seeded generator, so a run is
bit-identical for a given ``sim.seed``. :func:`measure` is the per-sample law
(:data:`~teleop_mj.core.signatures.SENSOR`); :class:`SideSensor` computes its parameters once.
"""
from __future__ import annotations

import math

import numpy as np

from teleop_mj.config import SideSensors
from teleop_mj.core.jit import njit
from teleop_mj.core.signatures import SENSOR

__all__ = ["SideSensor", "measure", "MODES", "STATE_SIZE"]

#: ``p[0]`` of :func:`measure`: how velocity and acceleration are obtained.
MODES = {"ideal": 0, "true": 1, "difference": 2, "kf": 3, "kp": 4, "kf_ss": 5, "kp_ss": 6}
#: Entries of the sensor state (the largest estimator: the Kalman state and its unrolled covariance).
STATE_SIZE = 9
# p: [mode, dt, 1/dt, has position noise, resolution, has force noise, estimator parameters ...]
_EST = 6


@njit
def _kalman(p, s, y, meas, predictor):
    """Time-varying Kalman recursion (constant-acceleration model), measurement then time update.

    p[_EST:] = (r, q, dt^2/2, dt^3/6, dt^2/2, dt); s = (x0, x1, x2, p00, p01, p02, p11, p12, p22), the prior.
    Writes the posterior x(k|k) (filter) or the prior x(k|k-1) (predictor) into meas[0:3].
    """
    r, q, h, b0, b1, b2, t = p[_EST], p[_EST + 1], p[_EST + 2], p[_EST + 3], p[_EST + 4], p[_EST + 5], p[1]
    x0, x1, x2 = s[0], s[1], s[2]
    p00, p01, p02, p11, p12, p22 = s[3], s[4], s[5], s[6], s[7], s[8]
    # S = C P C^T + R, K = P C^T / S
    sv = p00 + r
    k0, k1, k2 = p00 / sv, p01 / sv, p02 / sv
    e = y - x0
    u0, u1, u2 = x0 + k0 * e, x1 + k1 * e, x2 + k2 * e
    # Joseph form (I-KC)P(I-KC)^T + K R K^T, expanded: P_ij - K_i P_0j - K_j P_0i + K_i K_j S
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
        meas[0], meas[1], meas[2] = x0, x1, x2
    else:
        meas[0], meas[1], meas[2] = u0, u1, u2


@njit(SENSOR)
def measure(k, p, s, noise_x, noise_f, x, v, f, meas):
    """meas = (x_hat [m], v_hat [m/s], a_hat [m/s^2], f_hat [N]) of sample k (see the module docstring).

    Estimator state ``s``: ideal/true: (v(k-1),); difference: (y, v, a) of k-1; kf/kp: the prior x(k|k-1)
    and the upper triangle of P(k|k-1); kf_ss/kp_ss: the prior x(k|k-1).
    """
    mode = int(p[0])
    if p[3] != 0.0:
        x = x + noise_x[k]
    if p[4] != 0.0:
        x = math.floor(x / p[4] + 0.5) * p[4]
    if p[5] != 0.0:
        f = f + noise_f[k]
    meas[3] = f
    if mode == 0:  # ideal sensors on both sides: the loop's original form, a = dv * (1/dt)
        meas[0] = x
        meas[1] = v
        meas[2] = (v - s[0]) * p[2]
        s[0] = v
    elif mode == 1:  # true velocity beside a measured position
        meas[0] = x
        meas[1] = v
        meas[2] = (v - s[0]) / p[1]
        s[0] = v
    elif mode == 2:
        # v(k) = LPF[(y(k) - y(k-1)) / dt], a(k) = LPF[(v(k) - v(k-1)) / dt], pole alpha (0: no filter)
        alpha, beta, inv_dt = p[_EST], p[_EST + 1], p[2]
        vv = alpha * s[1] + beta * (x - s[0]) * inv_dt
        aa = alpha * s[2] + beta * (vv - s[1]) * inv_dt
        s[0], s[1], s[2] = x, vv, aa
        meas[0], meas[1], meas[2] = x, vv, aa
    elif mode == 3 or mode == 4:
        _kalman(p, s, x, meas, mode == 4)
    else:
        # steady-state: x(k|k) = x(k|k-1) + K_inf (y - x_0(k|k-1)), x(k+1|k) = A x(k|k)
        k0, k1, k2, h, t = p[_EST], p[_EST + 1], p[_EST + 2], p[_EST + 3], p[1]
        p0, p1, p2 = s[0], s[1], s[2]
        e = x - p0
        u0 = p0 + k0 * e
        u1 = p1 + k1 * e
        u2 = p2 + k2 * e
        s[0] = u0 + t * u1 + h * u2
        s[1] = u1 + t * u2
        s[2] = u2
        if mode == 5:
            meas[0], meas[1], meas[2] = u0, u1, u2
        else:
            meas[0], meas[1], meas[2] = p0, p1, p2


class SideSensor:
    """The measurement of one side: :func:`measure`'s parameters, its noise draws and its initial state.

    Args:
        cfg: the side's ``sensors.master`` / ``sensors.slave`` section.
        dt: sample time [s]; steps: samples of the run; rng: the side's own generator.
        both_ideal: True when both sides are ideal (the acceleration is then dv * (1/dt), as the loop
            always computed it; a side beside a non-ideal one divides by dt).

    Attributes:
        params: (6 + n,) float64; noise: (2, steps) float64 (position [m], force [N]; (2, 0) if none).
    """

    def __init__(self, cfg: SideSensors, *, dt: float, steps: int, rng: np.random.Generator,
                 both_ideal: bool = False) -> None:
        from teleop_mj.estimation.estimators import ConstantAccelerationModel, lowpass_coefficient, steady_state_gain

        self.cfg = cfg
        self.dt = dt = float(dt)
        self.ideal = cfg.ideal
        pos = rng.normal(0.0, cfg.position_noise, steps) if cfg.position_noise else None
        frc = rng.normal(0.0, cfg.force_noise, steps) if cfg.force_noise else None
        width = steps if (pos is not None or frc is not None) else 0
        self.noise = np.zeros((2, width))
        if pos is not None:
            self.noise[0] = pos
        if frc is not None:
            self.noise[1] = frc
        est = cfg.estimator
        kind = est.type
        extra: list[float] = []
        if kind == "ideal":
            mode = MODES["ideal"] if both_ideal else MODES["true"]
        elif kind == "difference":
            mode = MODES[kind]
            alpha = 0.0 if est.cutoff_hz is None else lowpass_coefficient(dt=dt, cutoff_hz=est.cutoff_hz)
            extra = [alpha, 1.0 - alpha]
        elif kind in ("kf", "kp"):
            mode = MODES[kind]
            model = ConstantAccelerationModel(dt=dt, q=est.q, r=est.r, p0=est.p0)  # validates
            h = 0.5 * model.dt * model.dt
            extra = [model.r, model.q, h, model.dt**3 / 6.0, h, model.dt, model.p0]
        else:
            mode = MODES[kind]
            model = ConstantAccelerationModel(dt=dt, q=est.q, r=est.r)
            k0, k1, k2 = (float(g) for g in steady_state_gain(model).gain)
            extra = [k0, k1, k2, 0.5 * model.dt * model.dt]
        self.mode = mode
        self.params = np.array([mode, dt, 1.0 / dt, 1.0 if pos is not None else 0.0,
                                cfg.position_resolution or 0.0, 1.0 if frc is not None else 0.0, *extra])

    def position(self, k: int, x: float) -> float:
        """Measured position [m] at sample k (noise, then quantisation), as :func:`measure` forms it."""
        if self.params[3]:
            x += self.noise[0, k]
        q = self.params[4]
        if q:
            x = math.floor(x / q + 0.5) * q
        return x

    def initial_state(self, x0: float, v0: float = 0.0) -> np.ndarray:
        """The estimator state before sample 0 (STATE_SIZE,), from the initial position x0 and velocity v0."""
        s = np.zeros(STATE_SIZE)
        if self.mode <= MODES["true"]:
            s[0] = v0
        else:
            s[0] = self.position(0, x0)  # y(-1) = y0, or the prior [y0, 0, 0]
            if self.mode in (MODES["kf"], MODES["kp"]):
                p0 = self.params[-1]
                s[3] = s[6] = s[8] = p0
        return s
