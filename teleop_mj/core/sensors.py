"""Measurement models: what each side's controller sees of its own device.

Position: true position + Gaussian noise (std ``position_noise`` [m]), then encoder quantisation to
``position_resolution`` [m] (round to nearest). Force: true force + Gaussian noise (``force_noise`` [N]).
Velocity and acceleration: from the side's estimator (:mod:`teleop_mj.estimation.estimators` for ``difference`` and
the Kalman family), or ``ideal`` (MuJoCo's joint velocity; acceleration by backward difference of it,
because the acceleration of the current sample is not known before the force is applied).

The force at the slave is the wall force MuJoCo applied over the previous sample: a force sensor sampled
at k reads what the constraint produced over [k-1, k) (MuJoCo computes the constraint force of [k, k+1)
only inside the step that uses tau(k)).

Noise is drawn for the whole run before the loop from the side's own seeded generator, so a run is
bit-identical for a given ``sim.seed``.
"""
from __future__ import annotations

import math

import numpy as np

from teleop_mj.config import SideSensors

__all__ = ["SideSensor"]


class SideSensor:
    """Measurement of one side: ``measure(k, x, v_true, f) -> (x_hat, v_hat, a_hat, f_hat)``."""

    def __init__(self, cfg: SideSensors, *, dt: float, steps: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.dt = float(dt)
        self.ideal = cfg.ideal
        # memoryviews of the float64 draws: Python floats per index at 8 bytes per sample (a list: 32).
        self._pos_noise = memoryview(rng.normal(0.0, cfg.position_noise, steps)) if cfg.position_noise else None
        self._force_noise = memoryview(rng.normal(0.0, cfg.force_noise, steps)) if cfg.force_noise else None
        self._q = cfg.position_resolution
        est = cfg.estimator
        if est.type == "ideal":
            self.estimator = None
        else:
            from teleop_mj.estimation.estimators import make_estimator

            self.estimator = make_estimator(est.type, dt=dt, q=est.q, r=est.r, p0=est.p0, cutoff_hz=est.cutoff_hz)
        self._v_prev = 0.0

    def position(self, k: int, x: float) -> float:
        """Measured position [m] at sample k."""
        if self._pos_noise is not None:
            x += self._pos_noise[k]
        if self._q:
            x = math.floor(x / self._q + 0.5) * self._q
        return x

    def reset(self, x0: float, v0: float = 0.0) -> None:
        self._v_prev = v0
        if self.estimator is not None:
            self.estimator.reset(self.position(0, x0))

    def measure(self, k: int, x: float, v_true: float, f: float) -> tuple[float, float, float, float]:
        y = self.position(k, x)
        if self.estimator is None:
            v, a = v_true, (v_true - self._v_prev) / self.dt
            self._v_prev = v_true
            xh = y
        else:
            xh, v, a = self.estimator.update(y)
        if self._force_noise is not None:
            f += self._force_noise[k]
        return (xh, v, a, f)
