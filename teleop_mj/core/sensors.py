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
from teleop_mj.errors import ConfigError

__all__ = ["SideSensor", "measure", "MODES", "STATE_SIZE"]

#: ``p[0]`` of :func:`measure`: how velocity and acceleration are obtained.
MODES = {"ideal": 0, "true": 1, "difference": 2, "kf": 3, "kp": 4, "kf_ss": 5, "kp_ss": 6}
#: Entries of the sensor state (the largest estimator: the Kalman state and its unrolled covariance).
STATE_SIZE = max(online.STATE_SIZE.values())
# p: [mode, dt, 1/dt, has position noise, resolution, has force noise, estimator parameters ...]
_EST = 6


@njit(SENSOR)
def measure(k, w, p, s, noise, x, v, f, meas):
    """meas = (x_hat [m], v_hat [m/s], a_hat [m/s^2], f_hat [N]) of sample k, each axis by axis (d = x.shape[1];
    meas[w] = x[0:d], v[d:2d], a[2d:3d], f[3d:4d]; see the module docstring).

    p = (mode, dt, 1/dt, has position noise, resolution [m], has force noise, estimator parameters ...);
    the estimator's parameters ``p[6:]`` and state ``s`` are those of its kernel in
    :mod:`teleop_mj.estimation.online` (d = 1 only); ideal/true: s = (v_i(k-1) for each axis i).
    noise[w] = (position noise of axes 0..d-1, force noise of axes 0..d-1) (2 d, steps).
    """
    mode = int(p[w, 0])
    d = x.shape[1]
    if mode <= 1:  # the velocity is MuJoCo's (ideal, or true beside a measured position), axis by axis
        for i in range(d):
            xi = x[w, i]
            vi = v[w, i]
            fi = f[w, i]
            if p[w, 3] != 0.0:
                xi = xi + noise[w, i, k]
            if p[w, 4] != 0.0:
                xi = math.floor(xi / p[w, 4] + 0.5) * p[w, 4]
            if p[w, 5] != 0.0:
                fi = fi + noise[w, d + i, k]
            meas[w, 3 * d + i] = fi
            meas[w, i] = xi
            meas[w, d + i] = vi
            if mode == 0:  # ideal sensors on both sides: the loop's original form, a = dv * (1/dt)
                meas[w, 2 * d + i] = (vi - s[w, i]) * p[w, 2]
            else:
                meas[w, 2 * d + i] = (vi - s[w, i]) / p[w, 1]
            s[w, i] = vi
    else:  # an in-loop estimator (one axis: SideSensor refuses d > 1); the world's rows as views
        xi = x[w, 0]
        fi = f[w, 0]
        if p[w, 3] != 0.0:
            xi = xi + noise[w, 0, k]
        if p[w, 4] != 0.0:
            xi = math.floor(xi / p[w, 4] + 0.5) * p[w, 4]
        if p[w, 5] != 0.0:
            fi = fi + noise[w, 1, k]
        meas[w, 3] = fi
        if mode == 2:
            meas[w, 0], meas[w, 1], meas[w, 2] = difference_step(p[w, _EST:], s[w], xi, 0)
        elif mode == 3 or mode == 4:
            meas[w, 0], meas[w, 1], meas[w, 2] = kalman_step(p[w, _EST:], s[w], xi, mode - 3)
        else:
            meas[w, 0], meas[w, 1], meas[w, 2] = steady_state_step(p[w, _EST:], s[w], xi, mode - 5)


class SideSensor:
    """The measurement of one side: :func:`measure`'s parameters, its noise draws and its initial state.

    Args:
        cfg: the side's ``sensors.master`` / ``sensors.slave`` section.
        dt: sample time [s]; steps: samples of the run; rng: the side's own generator.
        both_ideal: True when both sides are ideal (the acceleration is then dv * (1/dt), as the loop
            always computed it; a side beside a non-ideal one divides by dt).
        d: task axes (1: the 1-DoF scene); key: the config section, for the message refusing an estimator
            with d > 1.

    Attributes:
        params: (6 + n,) float64; noise: (2 d, steps) float64 (position [m] of each axis, then force [N]
            of each axis; (2 d, 0) if none).
    """

    def __init__(self, cfg: SideSensors, *, dt: float, steps: int, rng: np.random.Generator,
                 both_ideal: bool = False, d: int = 1, key: str = "sensors") -> None:
        self.cfg = cfg
        self.dt = dt = float(dt)
        self.ideal = cfg.ideal
        self.d = d
        est = cfg.estimator
        kind = est.type
        if d > 1 and kind != "ideal":
            raise ConfigError(f"{key}.estimator.type: {kind} estimates one axis; a task space of {d} axes "
                              f"needs ideal (noise and quantisation apply per axis)")
        # d = 1 draws exactly as before (one (steps,) stream each); d > 1 one row per axis
        shape = steps if d == 1 else (d, steps)
        pos = rng.normal(0.0, cfg.position_noise, shape) if cfg.position_noise else None
        frc = rng.normal(0.0, cfg.force_noise, shape) if cfg.force_noise else None
        width = steps if (pos is not None or frc is not None) else 0
        self.noise = np.zeros((2 * d, width))
        if pos is not None:
            self.noise[:d] = pos
        if frc is not None:
            self.noise[d:] = frc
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

    def position(self, k: int, x: float, axis: int = 0) -> float:
        """Measured position [m] of ``axis`` at sample k (noise, then quantisation), as :func:`measure` forms it."""
        if self.params[3]:
            x += self.noise[axis, k]
        q = self.params[4]
        if q:
            x = math.floor(x / q + 0.5) * q
        return x

    def initial_state(self, x0, v0=0.0) -> np.ndarray:
        """The estimator state before sample 0 (max(STATE_SIZE, d),), from the initial position x0 and
        velocity v0 (scalars, or (d,) per axis)."""
        s = np.zeros(max(STATE_SIZE, self.d))
        if self.mode <= MODES["true"]:
            s[:self.d] = v0
        else:
            x0 = float(np.asarray(x0).reshape(-1)[0])
            # y(-1) = y0, or the prior [y0, 0, 0] (and P0): the estimator's own initial state
            own = s[:online.STATE_SIZE[self.kind]]
            online.initial_state(self.kind, self.params[_EST:], self.position(0, x0), own)
        return s
