"""Independent reference forms of the wave-variable laws (docs/algorithms.md §2.1, §2.4), in plain Python.

Written from the equations, not from the kernels of :mod:`teleop_mj.core.couplings.wave`: the tests compare
the compiled laws with these on seeded random inputs and along simulated runs. Units: forces [N], velocities
[m/s], waves [sqrt(W)], b [N s/m].
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def encode(force: float, velocity: float, b: float) -> tuple[float, float]:
    """(u, v) = ((F + b xdot), (F - b xdot)) / sqrt(2b) of one port."""
    r = math.sqrt(2.0 * b)
    return (force + b * velocity) / r, (force - b * velocity) / r


def pf_master(velocity: float, v_m: float, b: float) -> tuple[float, float]:
    """PF master decoder: (F_m, u_m) = (b xdot_m + sqrt(2b) v_m, sqrt(2b) xdot_m + v_m)."""
    r = math.sqrt(2.0 * b)
    return b * velocity + r * v_m, r * velocity + v_m


def pp_master(force: float, v_m: float, b: float) -> tuple[float, float]:
    """PP master decoder: (xdot_md, u_m) = ((F_m - sqrt(2b) v_m)/b, sqrt(2/b) F_m - v_m)."""
    return (force - math.sqrt(2.0 * b) * v_m) / b, math.sqrt(2.0 / b) * force - v_m


def slave_port(u_s: float, c_s: float, g_s: float, b: float) -> tuple[float, float, float]:
    """Slave decoder with its PD loop closed: (F_s, xdot_sd, v_s).

    F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s), with G_s = B_s + K_s Ts and
    c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s).
    """
    r = math.sqrt(2.0 * b)
    f = (g_s * r * u_s + b * c_s) / (b + g_s)
    return f, (r * u_s - f) / b, math.sqrt(2.0 / b) * f - u_s


def pp_master_port(v_m: float, c_m: float, g_m: float, b: float) -> tuple[float, float, float]:
    """PP master decoder with its PD loop closed: (F_m, xdot_md, u_m).

    F_m = B_m (xdot_m - xdot_md) + K_m (x_m - x_md(k)) with backward Euler is F_m = c_m - G_m xdot_md,
    c_m = B_m xdot_m + K_m (x_m - x_md(k-1)); with xdot_md = (F_m - sqrt(2b) v_m)/b:
    F_m = (b c_m + G_m sqrt(2b) v_m) / (b + G_m).
    """
    r = math.sqrt(2.0 * b)
    f = (b * c_m + g_m * r * v_m) / (b + g_m)
    xd, u = pp_master(f, v_m, b)
    return f, xd, u


def reflection(z: float, b: float) -> float:
    """Reflection coefficient Gamma = (Z - b)/(Z + b) of a termination F = Z xdot."""
    return (z - b) / (z + b)


def limit_correction(u: float, delta: float) -> float:
    """u + delta clipped to [-|u|, |u|]."""
    return max(-abs(u), min(abs(u), u + delta))


@dataclass
class Gains:
    """What a side needs, in config terms: b, Ts, filter pole a (0: none), PD gains, drift gain, naive hold."""

    b: float
    dt: float
    a: float = 0.0
    damping: float = 0.0  # B_s (slave), B_m (PP master) or the local damping b_m (PF master) [N s/m]
    stiffness: float = 0.0  # K_s or K_m [N/m]
    drift_gain: float = 0.0  # lambda_d [1/s] (slave)
    naive_hold: bool = False


class Slave:
    """Reference slave: filter, drift correction, PD loop closed with the decoder. State: u_f, x_sd."""

    def __init__(self, g: Gains, x0: float) -> None:
        self.g, self.u_f, self.x_sd = g, 0.0, x0

    def step(self, x: float, v: float, u_in: float, x_m_remote: float, fresh: bool = True) -> dict:
        g = self.g
        if not (fresh or g.naive_hold):
            u_in = 0.0  # a re-delivered wave is not used twice
        u = g.a * self.u_f + (1.0 - g.a) * u_in
        self.u_f = u
        if g.drift_gain:
            u = limit_correction(u, math.sqrt(g.b / 2.0) * g.drift_gain * (x_m_remote - self.x_sd))
        c = -g.damping * v + g.stiffness * (self.x_sd - x)
        f, xd, v_s = slave_port(u, c, g.damping + g.stiffness * g.dt, g.b)
        self.x_sd += g.dt * xd
        return {"tau_s": f, "wave_u_s": u, "wave_v_s": v_s, "v_sd": xd, "P_s": f * xd, "P_port_s": f * xd}


class MasterPF:
    """Reference PF master: filter on v_m, decoder, local damping b_m. State: v_f."""

    def __init__(self, g: Gains) -> None:
        self.g, self.v_f = g, 0.0

    def step(self, x: float, v: float, w_in: float, fresh: bool = True) -> dict:
        g = self.g
        if not (fresh or g.naive_hold):
            w_in = 0.0
        w = g.a * self.v_f + (1.0 - g.a) * w_in
        self.v_f = w
        f, u = pf_master(v, w, g.b)
        return {"tau_m": -f - g.damping * v, "wave_u_m": u, "wave_v_m": w, "P_port_m": f * v, "x_m": x}


class MasterPP:
    """Reference PP master: filter on v_m, PD on x_md closed with the decoder. State: v_f, x_md."""

    def __init__(self, g: Gains, x0: float) -> None:
        self.g, self.v_f, self.x_md = g, 0.0, x0

    def step(self, x: float, v: float, w_in: float, fresh: bool = True) -> dict:
        g = self.g
        if not (fresh or g.naive_hold):
            w_in = 0.0
        w = g.a * self.v_f + (1.0 - g.a) * w_in
        self.v_f = w
        c = g.damping * v + g.stiffness * (x - self.x_md)
        f, xd, u = pp_master_port(w, c, g.damping + g.stiffness * g.dt, g.b)
        self.x_md += g.dt * xd
        return {"tau_m": -f, "wave_u_m": u, "wave_v_m": w, "P_port_m": f * xd, "v_md": xd, "x_m": x}
