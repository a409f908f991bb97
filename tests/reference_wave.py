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


# --------------------------------------------------------------------------------------------------------
# d task axes (docs/algorithms.md §2.6): every wave, filter and drift correction per axis, one b_i per axis
# (b I when all equal), port powers summed over the axes. numpy vectors of shape (d,).

import numpy as np  # noqa: E402


def vector_power(force: np.ndarray, velocity: np.ndarray) -> float:
    """F . xdot [W], summed in axis order from 0."""
    total = 0.0
    for f, v in zip(force.tolist(), velocity.tolist()):
        total += f * v
    return total


@dataclass
class GainsD:
    """Per-axis gains (arrays (d,), or numbers for every axis) of one side, as :class:`Gains`."""

    b: np.ndarray
    dt: float
    a: float = 0.0
    damping: np.ndarray | float = 0.0
    stiffness: np.ndarray | float = 0.0
    drift_gain: float = 0.0
    naive_hold: bool = False

    def __post_init__(self) -> None:
        self.b = np.asarray(self.b, dtype=float)
        self.damping = np.asarray(self.damping, dtype=float)
        self.stiffness = np.asarray(self.stiffness, dtype=float)


class SlaveD:
    """Reference slave in d axes: per-axis filter, per-axis energy-limited drift correction, per-axis PD loop
    closed with the decoder. State: u_f (d,), x_sd (d,)."""

    def __init__(self, g: GainsD, x0: np.ndarray) -> None:
        self.g = g
        self.u_f = np.zeros(len(x0))
        self.x_sd = np.array(x0, dtype=float)

    def step(self, x, v, u_in, x_m_remote, fresh: bool = True) -> dict:
        g = self.g
        x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
        u_in = np.asarray(u_in, dtype=float) if (fresh or g.naive_hold) else np.zeros_like(x)
        u = g.a * self.u_f + (1.0 - g.a) * u_in
        self.u_f = u.copy()
        if g.drift_gain:
            delta = np.sqrt(g.b / 2.0) * g.drift_gain * (np.asarray(x_m_remote) - self.x_sd)
            u = np.clip(u + delta, -np.abs(u), np.abs(u))
        r = np.sqrt(2.0 * g.b)
        c = -g.damping * v + g.stiffness * (self.x_sd - x)
        gs = g.damping + g.stiffness * g.dt
        f = (gs * r * u + g.b * c) / (g.b + gs)
        xd = (r * u - f) / g.b
        v_s = np.sqrt(2.0 / g.b) * f - u
        self.x_sd = self.x_sd + g.dt * xd
        return {"tau_s": f, "wave_u_s": u, "wave_v_s": v_s, "v_sd": xd, "P_port_s": vector_power(f, xd)}


class MasterPFD:
    """Reference PF master in d axes. State: v_f (d,)."""

    def __init__(self, g: GainsD, d: int) -> None:
        self.g, self.v_f = g, np.zeros(d)

    def step(self, x, v, w_in, fresh: bool = True) -> dict:
        g = self.g
        v = np.asarray(v, dtype=float)
        w_in = np.asarray(w_in, dtype=float) if (fresh or g.naive_hold) else np.zeros_like(v)
        w = g.a * self.v_f + (1.0 - g.a) * w_in
        self.v_f = w.copy()
        r = np.sqrt(2.0 * g.b)
        f, u = g.b * v + r * w, r * v + w
        return {"tau_m": -f - g.damping * v, "wave_u_m": u, "wave_v_m": w, "P_port_m": vector_power(f, v),
                "x_m": np.array(x, dtype=float)}


class MasterPPD:
    """Reference PP master in d axes. State: v_f (d,), x_md (d,)."""

    def __init__(self, g: GainsD, x0: np.ndarray) -> None:
        self.g, self.v_f, self.x_md = g, np.zeros(len(x0)), np.array(x0, dtype=float)

    def step(self, x, v, w_in, fresh: bool = True) -> dict:
        g = self.g
        x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
        w_in = np.asarray(w_in, dtype=float) if (fresh or g.naive_hold) else np.zeros_like(v)
        w = g.a * self.v_f + (1.0 - g.a) * w_in
        self.v_f = w.copy()
        r = np.sqrt(2.0 * g.b)
        c = g.damping * v + g.stiffness * (x - self.x_md)
        gm = g.damping + g.stiffness * g.dt
        f = (g.b * c + gm * r * w) / (g.b + gm)
        xd = (f - r * w) / g.b
        u = np.sqrt(2.0 / g.b) * f - w
        self.x_md = self.x_md + g.dt * xd
        return {"tau_m": -f, "wave_u_m": u, "wave_v_m": w, "P_port_m": vector_power(f, xd), "v_md": xd, "x_m": x}
