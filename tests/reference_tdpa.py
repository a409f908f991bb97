"""Independent reference forms of the TDPA laws (docs/algorithms.md §4, teleop_mj/core/couplings/tdpa.py),
in plain Python floats, for the tests to compare the compiled kernels with.

Nothing here is imported from the library's laws: the plain PF / PP demands are written from their textbook
form (tau_m = -C_m{v_m} + C_m{v_s} for PP, -C_m{v_m} - force_gain f_e for PF; tau_s = C_s{v_m - v_s}),
the observer and the controller from the equations of the module docstring.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

__all__ = ["pc_force", "plain_laws", "ReferenceSide", "reference_sides"]


def pc_force(tau_tl: float, budget: float, v: float, dt: float, eps: float) -> float:
    """The force closest to tau_tl with tau v dt + |tau| eps <= max(budget, 0): tau_tl clipped to that
    interval around 0 (the closed form of the projection)."""
    b = budget if budget > 0.0 else 0.0
    vdt = v * dt
    if tau_tl > 0.0:
        den = vdt + eps  # worst-case work per newton of a positive force
        if den <= 0.0 or tau_tl * den <= b:
            return tau_tl
        return b / den
    if tau_tl < 0.0:
        den = eps - vdt
        if den <= 0.0 or -tau_tl * den <= b:
            return tau_tl
        return -b / den
    return 0.0


Law = Callable[[tuple, tuple], float]


def plain_laws(arch) -> tuple[Law, Law]:
    """(law_m, law_s): the plain PF or PP demand [N] from (meas, rx) with meas = (x, v, a, f) of the side
    and rx = the other side's (x, v, a, f, ...) as received; ``arch`` a tdpa_pf / tdpa_pp config."""
    bm, km, bs, ks = arch.b_m, arch.k_m, arch.b_s, arch.k_s

    def law_s(meas, rx):  # C_s{v_m - v_s} in both
        return -(bs * meas[1] + ks * meas[0]) + (bs * rx[1] + ks * rx[0])

    if arch.type == "tdpa_pp":
        def law_m(meas, rx):
            return -(bm * meas[1] + km * meas[0]) + (bm * rx[1] + km * rx[0])
    else:
        fg = arch.force_gain

        def law_m(meas, rx):
            return -(bm * meas[1] + km * meas[0]) - fg * rx[3]
    return law_m, law_s


@dataclass
class ReferenceSide:
    """One side's observer and series PC (module docstring of the coupling), step by step.

    ``emit(meas)`` books w = tau(k-1) (x(k) - x(k-1)) into E_out (w > 0) or E_in, and returns the packet
    (x, v, a, f, E_in); ``act(meas, rx)`` returns tau(k) = pc_force(tau_TL, W guard, v, dt, eps) with
    W = rx E_in - E_out, and records (E_in, E_out, W, tau_TL) in ``signals``.
    """

    law: Law
    dt: float
    eps: float
    guard: float
    x_prev: float
    e_in: float = 0.0
    e_out: float = 0.0
    tau_prev: float = 0.0
    signals: list = field(default_factory=list)

    def emit(self, meas) -> tuple:
        w = self.tau_prev * (meas[0] - self.x_prev)
        if w > 0.0:
            self.e_out += w
        else:
            self.e_in += -w
        self.x_prev = meas[0]
        return (*meas[:4], self.e_in)

    def act(self, meas, rx) -> float:
        tau_tl = self.law(meas, rx)
        obs = rx[4] - self.e_out
        tau = pc_force(tau_tl, obs * self.guard, meas[1], self.dt, self.eps)
        self.tau_prev = tau
        self.signals.append((self.e_in, self.e_out, obs, tau_tl))
        return tau


def reference_sides(experiment, x_m0: float, x_s0: float) -> tuple[ReferenceSide, ReferenceSide]:
    """The master and slave reference sides of a tdpa experiment, starting at the positions x_m0, x_s0 [m]."""
    arch, dt = experiment.architecture, experiment.sim.dt
    strict = arch.pc == "strict"
    eps = arch.a_max * dt * dt if strict else 0.0
    guard = 1.0 - 1e-12 if strict else 1.0
    law_m, law_s = plain_laws(arch)
    return (ReferenceSide(law_m, dt, eps, guard, x_m0), ReferenceSide(law_s, dt, eps, guard, x_s0))


# --------------------------------------------------------------------------------------------------------
# d task axes (docs/algorithms.md §4.1), numpy vectors (d,)

import numpy as np  # noqa: E402


def pc_vector(tau_tl, budget: float, v, dt: float, eps: float) -> np.ndarray:
    """The series PC along the port velocity: the projection of tau_tl onto {tau: dt tau . v <= b},
    written as tau_perp + (component along v capped at b / (dt |v|)); then, for eps > 0, scaled so that
    the worst-case work dt tau . v + eps |tau| is at most b = max(budget, 0)."""
    tau_tl, v = np.asarray(tau_tl, dtype=float), np.asarray(v, dtype=float)
    b = max(budget, 0.0)
    tau = tau_tl.copy()
    speed = float(np.linalg.norm(v))
    if speed > 0.0:
        unit = v / speed
        along = float(np.dot(tau_tl, unit))
        if along * speed * dt > b:
            tau = tau_tl - along * unit + (b / (speed * dt)) * unit
    if eps > 0.0:
        work = dt * float(np.dot(tau, v)) + eps * float(np.linalg.norm(tau))
        if work > b:
            tau = tau * (b / work)
    return tau


@dataclass
class ReferenceSideD:
    """:class:`ReferenceSide` in d axes: observer with the vector work tau(k-1) . (x(k) - x(k-1)), PC
    :func:`pc_vector` (d >= 2). ``law(meas, rx) -> tau_TL`` (d,); meas = (x, v, a, f) arrays (d,); rx = the
    other side's (x, v, a, f, E_in)."""

    law: Callable
    dt: float
    eps: float
    guard: float
    x_prev: np.ndarray
    e_in: float = 0.0
    e_out: float = 0.0
    tau_prev: np.ndarray | None = None
    signals: list = field(default_factory=list)

    def emit(self, meas) -> tuple:
        if self.tau_prev is None:
            self.tau_prev = np.zeros(len(self.x_prev))
        w = float(np.dot(self.tau_prev, np.asarray(meas[0]) - self.x_prev))
        if w > 0.0:
            self.e_out += w
        else:
            self.e_in += -w
        self.x_prev = np.array(meas[0], dtype=float)
        return (*meas[:4], self.e_in)

    def act(self, meas, rx) -> np.ndarray:
        tau_tl = np.asarray(self.law(meas, rx), dtype=float)
        obs = rx[4] - self.e_out
        tau = pc_vector(tau_tl, obs * self.guard, meas[1], self.dt, self.eps)
        self.tau_prev = tau
        self.signals.append((self.e_in, self.e_out, obs, tau_tl))
        return tau
