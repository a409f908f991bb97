"""Lawrence's four-channel architecture with local force loops, and the plain PP and PF couplings.

Control laws (Lawrence 1993; local force loops C_mf = C6, C_sf = C5 after Hashtrudi-Zaad & Salcudean;
docs/algorithms.md §1.1), remote quantities delayed by the channel::

    tau_m = -C_m{v_m} - C_4{v_s} + C_mf f_h - C_2 f_e
    tau_s = -C_s{v_s} + C_1{v_m} + C_3 f_h - C_sf f_e

with C_m = B_m + K_m/s and C_s = B_s + K_s/s acting on velocity (so K on position from home), and
C_1, C_4 velocity operators of the form ``mass*s + damping + stiffness/s`` (:class:`Impedance`): they act
on the remote (acceleration, velocity, position). C_2, C_3, C_mf, C_sf are force gains.

Perfect transparency (seed §2, docs/algorithms.md §1.2)::

    C_1 = Z_s + C_s,  C_2 = 1 + C_mf,  C_3 = 1 + C_sf,  C_4 = -(Z_m + C_m),   Z = M s + D

The mass feed-forward needs accelerations estimated from past samples; with backward differences the full
feed-forward (gamma = 1, and 0.99) diverges in discrete time (docs/algorithms.md §1.1), so ``gamma`` scales it
(default 0.9).

Special cases: PP is C_1 = C_s, C_4 = -C_m, C_2 = C_3 = 0; PF is C_1 = C_s, C_2 = force gain, C_3 = C_4 = 0.
:func:`gains_of` resolves the two-port from the config (the hybrid analysis reads the same gains);
:func:`params` turns them into the laws' parameter vectors. Packets are the sides' measurements (x, v, a, f).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from teleop_mj.config import NonNegative, Strict
from teleop_mj.config.task import task_axes
from teleop_mj.errors import ConfigError
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import MEASUREMENT, CouplingSpec, Packet, Side, send_measurement
from teleop_mj.jit import njit
from teleop_mj.core.signatures import ACT

__all__ = ["Impedance", "FourChannelGains", "FourChannelConfig", "PPConfig", "PFConfig", "gains_of", "axis_gains",
           "PER_AXIS",
           "act_master", "act_slave", "params", "FOUR_CHANNEL", "PP", "PF"]


@dataclass(frozen=True)
class Impedance:
    """C(s) = mass * s + damping + stiffness / s acting on a velocity: C{v} = mass a + damping v + stiffness x.

    Units: mass [kg], damping [N s/m], stiffness [N/m].
    """

    mass: float = 0.0
    damping: float = 0.0
    stiffness: float = 0.0

    def __neg__(self) -> "Impedance":
        return Impedance(-self.mass, -self.damping, -self.stiffness)

    def __call__(self, s: complex):
        """Evaluate at the Laplace variable ``s`` (scalar or numpy array)."""
        return self.mass * s + self.damping + self.stiffness / s


@dataclass(frozen=True)
class FourChannelGains:
    """Every transfer function of the four-channel two-port (the hybrid analysis reads this).

    z_m, z_s: device impedances M s + D (master, slave). c_m, c_s: local controllers B + K/s.
    c1, c4: velocity channels (Impedance). c2, c3: force channels. c_mf, c_sf: local force loops.
    """

    z_m: Impedance
    z_s: Impedance
    c_m: Impedance
    c_s: Impedance
    c1: Impedance
    c2: float
    c3: float
    c4: Impedance
    c_mf: float = 0.0
    c_sf: float = 0.0


#: A gain of a diagonal matrix: one value for every task axis, or a list of one per axis.
Gain = NonNegative | tuple[NonNegative, ...]
#: The config keys that may be given per axis.
PER_AXIS = ("b_m", "k_m", "b_s", "k_s", "force_gain")


class _Local(Strict):
    """Local controllers C_m = b_m + k_m/s and C_s = b_s + k_s/s (defaults: docs/algorithms.md §0).

    In a task space of d axes each gain is a diagonal matrix: a scalar applies to every axis, a list gives
    one value per axis (:data:`PER_AXIS`).
    """

    b_m: Gain = 16.0
    k_m: Gain = 10.0
    b_s: Gain = 64.0
    k_s: Gain = 40.0

    @field_validator(*[k for k in PER_AXIS if k != "force_gain"], mode="before")
    @classmethod
    def _per_axis(cls, value):
        return tuple(value) if isinstance(value, list) else value


class ImpedanceConfig(Strict):
    mass: float = 0.0
    damping: float = 0.0
    stiffness: float = 0.0


class FourChannelConfig(_Local):
    """``architecture.type: four_channel``.

    transparent: true sets C_1..C_4 from the perfect-transparency conditions (then c1..c4 must be absent);
    gamma scales the mass feed-forward in C_1, C_4. With transparent false, c1..c4 are given explicitly
    (absent ones are zero).
    """

    type: Literal["four_channel"]
    transparent: bool = True
    gamma: Annotated[float, Field(ge=0, le=1)] = 0.9
    c_mf: float = 0.0
    c_sf: float = 0.0
    c1: ImpedanceConfig | None = None
    c2: float | None = None
    c3: float | None = None
    c4: ImpedanceConfig | None = None

    @model_validator(mode="after")
    def _exclusive(self) -> "FourChannelConfig":
        if self.transparent:
            for key in ("c1", "c2", "c3", "c4"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key}: set by transparent: true; set transparent: false to give it")
        return self


class PPConfig(_Local):
    """``architecture.type: pp``: position-position, tau_m = C_m{v_s - v_m}, tau_s = C_s{v_m - v_s}."""

    type: Literal["pp"]


class PFConfig(_Local):
    """``architecture.type: pf``: position-force, tau_s = C_s{v_m - v_s}, tau_m = -C_m{v_m} - force_gain f_e.

    The master's local controller C_m is off by default (b_m = k_m = 0): the operator feels the reflected
    force alone. Give b_m (damping injection) or k_m to study Lawrence's PF with a local loop.
    """

    type: Literal["pf"]
    b_m: Gain = 0.0
    k_m: Gain = 0.0
    force_gain: float | tuple[float, ...] = 1.0

    @field_validator("force_gain", mode="before")
    @classmethod
    def _per_axis_force(cls, value):
        return tuple(value) if isinstance(value, list) else value


def gains_of(experiment) -> FourChannelGains:
    """Resolve the two-port transfer functions of a four_channel / pp / pf experiment (one axis: per-axis
    gains are resolved by :func:`axis_gains`). Z_m = master.mass s + master.damping (likewise the slave):
    for MJCF devices these are the nominal task-space mass and damping the model-based channels use.

    Raises:
        ConfigError: a gain is given per axis (a list): the two-port of one axis is :func:`axis_gains`'s.
    """
    arch = experiment.architecture
    for key in PER_AXIS:
        if isinstance(getattr(arch, key, None), tuple):
            raise ConfigError(f"architecture.{key}: per-axis gains have one two-port per axis; this needs one")
    m, s = experiment.master, experiment.slave
    z_m, z_s = Impedance(m.mass, m.damping), Impedance(s.mass, s.damping)
    c_m, c_s = Impedance(0.0, arch.b_m, arch.k_m), Impedance(0.0, arch.b_s, arch.k_s)
    if arch.type == "pp":
        return FourChannelGains(z_m, z_s, c_m, c_s, c1=c_s, c2=0.0, c3=0.0, c4=-c_m)
    if arch.type == "pf":
        return FourChannelGains(z_m, z_s, c_m, c_s, c1=c_s, c2=arch.force_gain, c3=0.0, c4=Impedance())
    if arch.transparent:
        g = arch.gamma
        c1 = Impedance(g * s.mass, s.damping + arch.b_s, arch.k_s)
        c4 = Impedance(-g * m.mass, -(m.damping + arch.b_m), -arch.k_m)
        return FourChannelGains(
            z_m, z_s, c_m, c_s, c1=c1, c2=1.0 + arch.c_mf, c3=1.0 + arch.c_sf, c4=c4, c_mf=arch.c_mf, c_sf=arch.c_sf
        )

    def imp(c: ImpedanceConfig | None) -> Impedance:
        return Impedance() if c is None else Impedance(c.mass, c.damping, c.stiffness)

    return FourChannelGains(
        z_m, z_s, c_m, c_s,
        c1=imp(arch.c1), c2=arch.c2 or 0.0, c3=arch.c3 or 0.0, c4=imp(arch.c4),
        c_mf=arch.c_mf, c_sf=arch.c_sf,
    )


@njit(ACT)
def act_master(k, w, p, s, meas, rx, tau, sig):
    """Per axis i: tau_m,i = -(B_m v_m + K_m x_m) - (M_4 a_s + B_4 v_s + K_4 x_s) + C_mf f_h - C_2 f_e.

    d = meas.shape[1] // 4 axes; p = (B_m, K_m, M_4, B_4, K_4, C_mf, C_2), each d entries (one per axis:
    diagonal gain matrices); meas = (x_m, v_m, a_m, f_h); rx = (x_s, v_s, a_s, f_e) delayed, each d entries.
    """
    d = meas.shape[1] // 4
    for i in range(d):
        tau[w, i] = (-(p[w, i] * meas[w, d + i] + p[w, d + i] * meas[w, i])
                     - (p[w, 2 * d + i] * rx[w, 2 * d + i] + p[w, 3 * d + i] * rx[w, d + i] + p[w, 4 * d + i] * rx[w, i])
                     + p[w, 5 * d + i] * meas[w, 3 * d + i] - p[w, 6 * d + i] * rx[w, 3 * d + i])


@njit(ACT)
def act_slave(k, w, p, s, meas, rx, tau, sig):
    """Per axis i: tau_s,i = -(B_s v_s + K_s x_s) + (M_1 a_m + B_1 v_m + K_1 x_m) + C_3 f_h - C_sf f_e.

    p = (B_s, K_s, M_1, B_1, K_1, C_3, C_sf), each d entries; meas = (x_s, v_s, a_s, f_e);
    rx = (x_m, v_m, a_m, f_h) delayed, each d entries.
    """
    d = meas.shape[1] // 4
    for i in range(d):
        tau[w, i] = (-(p[w, i] * meas[w, d + i] + p[w, d + i] * meas[w, i])
                     + (p[w, 2 * d + i] * rx[w, 2 * d + i] + p[w, 3 * d + i] * rx[w, d + i] + p[w, 4 * d + i] * rx[w, i])
                     + p[w, 5 * d + i] * rx[w, 3 * d + i] - p[w, 6 * d + i] * meas[w, 3 * d + i])


def axis_gains(experiment, d: int) -> list[FourChannelGains]:
    """The two-port gains of each of the d task axes: a per-axis gain (a list) takes its axis's value, a
    scalar applies to every axis.

    Raises:
        ConfigError: a list whose length is not d (naming the key).
    """
    arch = experiment.architecture
    lists = {key: getattr(arch, key) for key in PER_AXIS if isinstance(getattr(arch, key, None), tuple)}
    for key, values in lists.items():
        if len(values) != d:
            raise ConfigError(f"architecture.{key}: {len(values)} values for a task space of {d} axes")
    if not lists:
        return [gains_of(experiment)] * d
    out = []
    for i in range(d):
        axis = arch.model_copy(update={key: values[i] for key, values in lists.items()})
        out.append(gains_of(experiment.model_copy(update={"architecture": axis})))
    return out


def params(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s) of :func:`act_master` / :func:`act_slave` from the resolved two-port gains of each axis:
    parameter j of axis i at ``p[j * d + i]`` (d = 1: the 1-DoF vectors)."""
    gs = axis_gains(experiment, task_axes(experiment))
    p_m = [[g.c_m.damping, g.c_m.stiffness, g.c4.mass, g.c4.damping, g.c4.stiffness, g.c_mf, g.c2] for g in gs]
    p_s = [[g.c_s.damping, g.c_s.stiffness, g.c1.mass, g.c1.damping, g.c1.stiffness, g.c3, g.c_sf] for g in gs]
    # (d, 7) -> parameter-major: each parameter's d axis values consecutive
    return np.array(p_m, dtype=float).T.ravel(), np.array(p_s, dtype=float).T.ravel()


_MASTER = Side(emit=send_measurement, act=act_master)
_SLAVE = Side(emit=send_measurement, act=act_slave)
_PACKET = Packet(MEASUREMENT, vector=MEASUREMENT)


def _spec(name: str, config: type, summary: str, example: dict | None = None) -> CouplingSpec:
    return CouplingSpec(name=name, config=config, summary=summary, master=_MASTER, slave=_SLAVE,
                        packet_ms=_PACKET, packet_sm=_PACKET, params=params, example=example or {})


FOUR_CHANNEL = register(_spec("four_channel", FourChannelConfig, "Lawrence four-channel with local force loops"))
PP = register(_spec("pp", PPConfig, "plain delayed position-position", {"channel": {"delay": 10}}))
PF = register(_spec("pf", PFConfig, "plain delayed position-force", {"channel": {"delay": 10}}))
