"""Lawrence's four-channel architecture with local force loops, and the plain PP and PF couplings.

Control laws (Lawrence 1993; local force loops C_mf = C6, C_sf = C5 after Hashtrudi-Zaad & Salcudean;
docs/algorithms.md §1.1), remote quantities delayed by the channel::

    tau_m = -C_m{v_m} - C_4{v_s} + C_mf f_h - C_2 f_e
    tau_s = -C_s{v_s} + C_1{v_m} + C_3 f_h - C_sf f_e

with C_m = B_m + K_m/s and C_s = B_s + K_s/s acting on velocity (so K on position from home), and C_1, C_4
velocity operators ``mass*s + damping + stiffness/s`` acting on the remote (acceleration, velocity,
position). PP is C_1 = C_s, C_4 = -C_m, C_2 = C_3 = 0; PF is C_1 = C_s, C_2 = force gain, C_3 = C_4 = 0
(:func:`~teleop_mj.architectures.four_channel.gains_of` resolves them from the config). Packets are the
sides' measurements (x, v, a, f).
"""
from __future__ import annotations

import numpy as np

from teleop_mj.architectures.four_channel import FourChannelConfig, PFConfig, PPConfig, gains_of
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import MEASUREMENT, CouplingSpec, Packet, Side, send_measurement
from teleop_mj.core.jit import njit
from teleop_mj.core.signatures import ACT

__all__ = ["act_master", "act_slave", "params", "FOUR_CHANNEL", "PP", "PF"]


@njit(ACT)
def act_master(k, p, s, meas, rx, tau, sig):
    """tau_m = -(B_m v_m + K_m x_m) - (M_4 a_s + B_4 v_s + K_4 x_s) + C_mf f_h - C_2 f_e.

    p = (B_m, K_m, M_4, B_4, K_4, C_mf, C_2); meas = (x_m, v_m, a_m, f_h); rx = (x_s, v_s, a_s, f_e) delayed.
    """
    tau[0] = (-(p[0] * meas[1] + p[1] * meas[0]) - (p[2] * rx[2] + p[3] * rx[1] + p[4] * rx[0])
              + p[5] * meas[3] - p[6] * rx[3])


@njit(ACT)
def act_slave(k, p, s, meas, rx, tau, sig):
    """tau_s = -(B_s v_s + K_s x_s) + (M_1 a_m + B_1 v_m + K_1 x_m) + C_3 f_h - C_sf f_e.

    p = (B_s, K_s, M_1, B_1, K_1, C_3, C_sf); meas = (x_s, v_s, a_s, f_e); rx = (x_m, v_m, a_m, f_h) delayed.
    """
    tau[0] = (-(p[0] * meas[1] + p[1] * meas[0]) + (p[2] * rx[2] + p[3] * rx[1] + p[4] * rx[0])
              + p[5] * rx[3] - p[6] * meas[3])


def params(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s) of :func:`act_master` / :func:`act_slave` from the resolved two-port gains."""
    g = gains_of(experiment)
    p_m = [g.c_m.damping, g.c_m.stiffness, g.c4.mass, g.c4.damping, g.c4.stiffness, g.c_mf, g.c2]
    p_s = [g.c_s.damping, g.c_s.stiffness, g.c1.mass, g.c1.damping, g.c1.stiffness, g.c3, g.c_sf]
    return np.array(p_m, dtype=float), np.array(p_s, dtype=float)


_MASTER = Side(emit=send_measurement, act=act_master)
_SLAVE = Side(emit=send_measurement, act=act_slave)
_PACKET = Packet(MEASUREMENT)


def _spec(name: str, config: type, summary: str, example: dict | None = None) -> CouplingSpec:
    return CouplingSpec(name=name, config=config, summary=summary, master=_MASTER, slave=_SLAVE,
                        packet_ms=_PACKET, packet_sm=_PACKET, params=params, example=example or {})


FOUR_CHANNEL = register(_spec("four_channel", FourChannelConfig, "Lawrence four-channel with local force loops"))
PP = register(_spec("pp", PPConfig, "plain delayed position-position", {"channel": {"delay": 10}}))
PF = register(_spec("pf", PFConfig, "plain delayed position-force", {"channel": {"delay": 10}}))
