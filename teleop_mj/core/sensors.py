"""Measurement models: what each side's controller sees of its own device, as one compiled law.

Position: true position + Gaussian noise (std ``position_noise`` [m]), then encoder quantisation to
``position_resolution`` [m] (round to nearest). Force: true force + Gaussian noise (``force_noise`` [N]).
Velocity and acceleration: from the side's in-loop estimator (backward ``difference`` with an optional
low-pass, the time-varying Kalman filter ``kf`` / predictor ``kp``, their steady-state forms ``kf_ss`` /
``kp_ss``: docs/algorithms.md §5.1; the compiled step kernels of :mod:`teleop_mj.estimation.online`, which
:func:`~teleop_mj.estimation.estimators.make_estimator` wraps too), or ``ideal`` (MuJoCo's joint velocity; acceleration by backward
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
from teleop_mj.jit import njit
from teleop_mj.core.signatures import SENSOR
from teleop_mj.estimation import online
from teleop_mj.estimation.online import difference_step, kalman_step, steady_state_step

__all__ = ["SideSensor", "measure", "MODES", "STATE_SIZE"]

#: ``p[0]`` of :func:`measure`: how velocity and acceleration are obtained.
MODES = {"ideal": 0, "true": 1, "difference": 2, "kf": 3, "kp": 4, "kf_ss": 5, "kp_ss": 6}
#: Entries of the sensor state (the largest estimator: the Kalman state and its unrolled covariance).
STATE_SIZE = max(online.STATE_SIZE.values())
# p: [mode, dt, 1/dt, has position noise, resolution, has force noise, estimator parameters ...]
_EST = 6


@njit(SENSOR)
def measure(k, w, p, s, noise, x, v, f, meas):
    """meas = (x_hat [m], v_hat [m/s], a_hat [m/s^2], f_hat [N]) of sample k (see the module docstring).

    p = (mode, dt, 1/dt, has position noise, resolution [m], has force noise, estimator parameters ...);
    the estimator's parameters ``p[6:]`` and state ``s`` are those of its kernel in
    :mod:`teleop_mj.estimation.online` (ideal/true: s = (v(k-1),)).
    """
    mode = int(p[w, 0])
    if p[w, 3] != 0.0:
        x = x + noise[w, 0, k]
    if p[w, 4] != 0.0:
        x = math.floor(x / p[w, 4] + 0.5) * p[w, 4]
    if p[w, 5] != 0.0:
        f = f + noise[w, 1, k]
    meas[w, 3] = f
    if mode == 0:  # ideal sensors on both sides: the loop's original form, a = dv * (1/dt)
        meas[w, 0] = x
        meas[w, 1] = v
        meas[w, 2] = (v - s[w, 0]) * p[w, 2]
        s[w, 0] = v
    elif mode == 1:  # true velocity beside a measured position
        meas[w, 0] = x
        meas[w, 1] = v
        meas[w, 2] = (v - s[w, 0]) / p[w, 1]
        s[w, 0] = v
    elif mode == 2:  # the estimators' kernels take the world's rows (views: estimators are the slow path)
        meas[w, 0], meas[w, 1], meas[w, 2] = difference_step(p[w, _EST:], s[w], x, 0)
    elif mode == 3 or mode == 4:
        meas[w, 0], meas[w, 1], meas[w, 2] = kalman_step(p[w, _EST:], s[w], x, mode - 3)
    else:
        meas[w, 0], meas[w, 1], meas[w, 2] = steady_state_step(p[w, _EST:], s[w], x, mode - 5)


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
        self.kind = kind
        if kind == "ideal":
            mode = MODES["ideal"] if both_ideal else MODES["true"]
            extra = np.zeros(0)
        else:
            mode = MODES[kind]
            extra = online.parameters(kind, dt=dt, q=est.q, r=est.r, p0=est.p0, cutoff_hz=est.cutoff_hz)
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
            # y(-1) = y0, or the prior [y0, 0, 0] (and P0): the estimator's own initial state
            own = s[:online.STATE_SIZE[self.kind]]
            online.initial_state(self.kind, self.params[_EST:], self.position(0, x0), own)
        return s
