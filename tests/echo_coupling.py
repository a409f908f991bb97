"""A test coupling that records signals: PP's laws, each side also writing its force as a signal.

It exercises the coupling-signal tables (each side's ``sig`` row written into the final (n_sig, steps)
table at every sample) without depending on any family that declares signals.
"""
from __future__ import annotations

import dataclasses

from teleop_mj.core.couplings import spec_of
from teleop_mj.core.couplings.four_channel import act_master, act_slave
from teleop_mj.jit import njit
from teleop_mj.core.signatures import ACT


@njit(ACT)
def _echo_master(k, w, p, s, meas, rx, tau, sig):
    act_master(k, w, p, s, meas, rx, tau, sig)
    sig[w, 0] = tau[w, 0]
    sig[w, 1] = float(k)


@njit(ACT)
def _echo_slave(k, w, p, s, meas, rx, tau, sig):
    act_slave(k, w, p, s, meas, rx, tau, sig)
    sig[w, 0] = tau[w, 0]


def echo_spec(name: str = "four_channel"):
    """The spec of ``name`` with signals ``tau_m_echo``, ``k_echo`` (master) and ``tau_s_echo`` (slave)."""
    base = spec_of(name)
    master = dataclasses.replace(base.master, act=_echo_master, signals=("tau_m_echo", "k_echo"))
    slave = dataclasses.replace(base.slave, act=_echo_slave, signals=("tau_s_echo",))
    return dataclasses.replace(base, master=master, slave=slave)


def run_with(sim, spec):
    """Run the built ``sim`` (same config as ``spec``'s base) with ``spec``'s laws and signals."""
    sim.spec = sim.coupling = spec
    return sim.run()
