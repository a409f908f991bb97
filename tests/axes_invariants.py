"""The passivity invariants of issue 16's acceptance in d task axes, as functions of a finished trace.

Each takes the signals dict of a run (the harness's ``tests/axes_harness.py``, or a
:class:`teleop_mj.core.loop.Result`'s ``signals`` of the engine, ``tests/test_mdof_acceptance.py``; the
task forces are ``tau_*_task`` there, ``tau_*`` the joint torques), with the names ``x_*, v_*, tau_*``
(T, d) task-space arrays and the couplings' signals, vector ones (T, d); each raises
AssertionError with the sample and the size of a violation. Energies are in J; ``tol`` is the round-off
allowed [J].
"""
from __future__ import annotations

import numpy as np


def _rows(a: np.ndarray) -> np.ndarray:
    return a[:, None] if a.ndim == 1 else a


def _energy(a: np.ndarray) -> np.ndarray:
    """sum over the axes of a^2 per sample, (T,)."""
    return np.sum(_rows(a) ** 2, axis=1)


def wave_channel_energy(signals: dict, *, tol: float = 1e-12) -> None:
    """The sampled wave channel is passive in d axes (docs/algorithms.md §2.3, §2.6).

    1. E_channel(k) = Ts sum_{j<=k} (P_port_m - P_port_s)(j) is, sample by sample, the wave-domain balance
       (Ts/2) sum_{j<=k} [(|u_m|^2 - |u_s|^2) + (|v_s|^2 - |v_m|^2)] (|.| over the axes; u_s, v_m the waves
       used, after filter and drift correction): an identity of the encoders, to round-off.
    2. Each wave's energy arrives at most once: sum_{j<=k} |u_s|^2 <= sum_{j<=k} |u_m|^2 and likewise
       for v, at every k (loss, jitter, merges and holds only drop waves; filters and the correction only
       shrink them), hence E_channel(k) >= 0.
    """
    dt = signals["t"][1]
    e = signals["E_channel"]
    sent_u, used_u = np.cumsum(_energy(signals["wave_u_m"])), np.cumsum(_energy(signals["wave_u_s"]))
    sent_v, used_v = np.cumsum(_energy(signals["wave_v_s"])), np.cumsum(_energy(signals["wave_v_m"]))
    balance = 0.5 * dt * ((sent_u - used_u) + (sent_v - used_v))
    scale = 0.5 * dt * (sent_u + sent_v) + 1.0
    err = np.abs(e - balance) / scale
    assert err.max() <= 1e-12, f"wave balance off by {err.max():.3g} (relative) at k = {int(err.argmax())}"
    for name, gap in (("u", sent_u - used_u), ("v", sent_v - used_v)):
        bad = gap < -tol * (1.0 + sent_u + sent_v)
        assert not bad.any(), f"wave {name} used more energy than was sent, at k = {int(np.argmax(bad))}"
    assert e.min() >= -tol, f"E_channel = {e.min():.3g} J < 0 at k = {int(e.argmin())}"


def tank_bookkeeping(signals: dict, h_m0: float, h_s0: float, *, strict: bool, tol: float = 1e-12) -> None:
    """The two tanks' energy is conserved in d axes (docs/algorithms.md §3.7, §3.8).

    1. H_m + H_s + E_flight + E_delivered_m + E_delivered_s = H_m(0) + H_s(0) at every k (E_flight =
       sent - accepted, both ways; E_delivered the work sum_i tau_i dq_i of the held forces).
    2. ``strict``: H(k) >= -strict_deficit(k) on each side (>= 0 while the per-axis premise held);
       predictive: no bound is claimed beyond the identity.
    3. Passivity: the true work of both actuators, sum_k tau(k) . (x(k+1) - x(k)), never exceeds the initial
       energy plus what the TLC took from the operator.
    """
    e0 = h_m0 + h_s0
    flight = (signals["E_sent_m"] - signals["E_received_s"]) + (signals["E_sent_s"] - signals["E_received_m"])
    residual = signals["H_m"] + signals["H_s"] + flight + signals["E_delivered_m"] + signals["E_delivered_s"] - e0
    k = int(np.abs(residual).argmax())
    # round-off of a few thousand running sums: measured <= 3e-14 J on 1 J in 3000 samples
    assert abs(residual[k]) <= 100 * tol * max(e0, 1.0), f"bookkeeping residual {residual[k]:.3g} J at k = {k}"
    if strict:
        for side in "ms":
            low = signals[f"H_{side}"] + signals[f"strict_deficit_{side}"]
            assert low.min() >= -tol, f"H_{side} below -deficit by {-low.min():.3g} J at k = {int(low.argmin())}"
    # the task forces (an engine run of MJCF devices records joint torques as tau_*, the task's as tau_*_task)
    tau_m, tau_s = (_rows(signals.get(f"tau_{j}_task", signals[f"tau_{j}"])) for j in "ms")
    work = np.concatenate([[0.0], np.cumsum(
        np.sum(tau_m[:-1] * np.diff(_rows(signals["x_m"]), axis=0), axis=1)
        + np.sum(tau_s[:-1] * np.diff(_rows(signals["x_s"]), axis=0), axis=1))])
    allowed = e0 + signals["E_tlc"] + tol * 1e3
    assert (work <= allowed).all(), f"the actuators delivered {np.max(work - allowed):.3g} J too much"


def tdpa_port_inequality(signals: dict, *, tol: float = 1e-12) -> None:
    """TDPA's two-port inequality in d axes (docs/algorithms.md §4, §4.1): after the controller, at every
    sample, E_out of each port is at most the E_in the other port had reported (the observer
    E_obs = E_in,other(received) - E_out >= 0), given the strict variant's acceleration bound held."""
    for side in "ms":
        obs = signals[f"E_obs_{side}"]
        assert obs.min() >= -tol, f"E_obs_{side} = {obs.min():.3g} J at k = {int(obs.argmin())}"
