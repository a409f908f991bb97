"""The per-sample map of one device (mass, damping) under a held force, as the simulator's sampled loop
steps it: zero-order hold, any one-step map (A, B), or MuJoCo's own integrator (docs/algorithms.md §1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop_mj.analysis.rational import _Rational

__all__ = ["PlantDiscretization"]


@dataclass(frozen=True)
class PlantDiscretization:
    """Per-sample map of one device under a held force u: v+ = e v + b u, x+ = x + alpha v + beta u.

    Attributes:
        e: velocity pole [-]. b: velocity input gain [m/(N s)]. alpha: position from velocity [s].
        beta: position from force [m/N].
    """

    e: float
    b: float
    alpha: float
    beta: float

    @classmethod
    def zoh(cls, mass: float, damping: float, dt: float) -> "PlantDiscretization":
        """Exact ZOH integration of M a + D v = u over one sample dt [s] (docs/algorithms.md §0)."""
        if damping == 0.0:
            return cls(e=1.0, b=dt / mass, alpha=dt, beta=dt * dt / (2.0 * mass))
        e = float(np.exp(-damping * dt / mass))
        alpha = mass * (1.0 - e) / damping
        return cls(e=e, b=(1.0 - e) / damping, alpha=alpha, beta=(dt - alpha) / damping)

    @classmethod
    def from_step(cls, a: np.ndarray, b: np.ndarray) -> "PlantDiscretization":
        """From a one-sample map [x+, v+] = a [x, v] + b u with a = [[1, alpha], [0, e]], b = [beta, b]."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float).reshape(2)
        if not (a[0, 0] == 1.0 and a[1, 0] == 0.0):
            raise ValueError("a: the position must not feed back (a[0,0] = 1, a[1,0] = 0)")
        return cls(e=float(a[1, 1]), b=float(b[1]), alpha=float(a[0, 1]), beta=float(b[0]))

    @classmethod
    def mujoco(
        cls, mass: float, damping: float, dt: float, *, substeps: int = 1, integrator: str = "implicitfast"
    ) -> "PlantDiscretization":
        """The map MuJoCo applies to a 1-DoF slider with joint damping over dt = substeps * h.

        ``euler``, ``implicitfast``, ``implicit`` integrate joint damping implicitly and the position
        semi-implicitly: v+ = (M v + h u)/(M + h D), x+ = x + h v+ (checked against mj_step to 0.0).
        ``rk4``: the classical RK4 map of [x, v]' = F [x, v] + G u with u held. Substeps compose.
        """
        h = dt / substeps
        if integrator in ("euler", "implicitfast", "implicit"):
            e1, b1 = mass / (mass + h * damping), h / (mass + h * damping)
            a1 = np.array([[1.0, h * e1], [0.0, e1]])
            g1 = np.array([h * b1, b1])
        elif integrator == "rk4":
            f = np.array([[0.0, 1.0], [0.0, -damping / mass]])
            g = np.array([0.0, 1.0 / mass])
            hf = h * f
            eye = np.eye(2)
            a1 = eye + hf + hf @ hf / 2 + hf @ hf @ hf / 6 + hf @ hf @ hf @ hf / 24
            g1 = h * (eye + hf / 2 + hf @ hf / 6 + hf @ hf @ hf / 24) @ g
        else:
            raise ValueError(f"integrator: one of euler, implicitfast, implicit, rk4 (got {integrator!r})")
        a, g_tot = np.eye(2), np.zeros(2)
        for _ in range(substeps):
            a, g_tot = a1 @ a, a1 @ g_tot + g1
        return cls.from_step(a, g_tot)

    def impedance(self) -> _Rational:
        """Z^d(z) = U/V = (z - e)/b [N s/m]."""
        return _Rational([1.0 / self.b, -self.e / self.b])

    def position(self) -> _Rational:
        """Q(z) = X/V = (alpha + beta (z - e)/b)/(z - 1) [s]."""
        return _Rational([self.beta / self.b, self.alpha - self.beta * self.e / self.b], [1.0, -1.0])

    def sample_over_mean(self, dt: float) -> _Rational:
        """W(z) = V / V̄ [-]: sampled velocity v(k) over the mean velocity (x(k+1) - x(k))/dt of the sample.

        V̄ = (z - 1) X / dt = (z - 1) Q(z) V / dt, so W = dt / ((z - 1) Q(z)), a first-order lag.
        """
        return _Rational([dt], [self.beta / self.b, self.alpha - self.beta * self.e / self.b])
