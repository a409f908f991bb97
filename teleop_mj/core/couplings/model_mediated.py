"""Model-mediated teleoperation (``mmt``): the master renders a local wall model that the slave estimates.

After Mitra & Niemeyer ("Model-mediated telemanipulation", IJRR 27(2), 2008; docs/algorithms.md §7): the
slave follows the delayed master and fits a wall model to its own contact data; it sends the model, not
its force; the master renders the model locally, so the force the operator feels never passes the delay.

Slave (identifies the wall, follows the master), with the master's (x_m, v_m) received N samples late::

    in contact (f_e(k) > contact_force):  RLS on  f_e(k) = K (x_s(k-1) - x_c) + B v_s(k-1) + c
    model:   K^ = K,  B^ = max(B, 0),  x_e^ = x_c - c / K     (valid after min_samples, while K > 0)
    tau_s = k_s (x_m - x_s) + b_s (v_m - v_s) + max(K^ (x_m - x_e^) + B^ v_m, 0) [x_m > x_e^, feedforward]

``f_e(k)`` is the wall force over [k-1, k) (docs/algorithms.md §0), the Kelvin-Voigt response to the state
of k-1, hence the regressor of the previous sample; ``x_c`` (the slave's position at the first contact)
only centres the regressor. The RLS recursion is that of docs/algorithms.md §5.2.

Master (renders the newest model it received, passively)::

    tau_m = -K_r max(x_m - x_r, 0)
    while x_m <= x_r (no rendered penetration), or before any model:  K_r = K^,  x_r = max(x_e^, x_m)

The rendered model changes only where it stores no energy (zero penetration before and after), so the
master's actuator is a passive one-port whatever the channel does: with A(n) = -sum tau_m(k) dx_m(k) the
energy it absorbed, A(n) >= -eps(n), eps the ZOH excess sum K_r(k) dx_m(k)^2 / 2 over the samples in or
entering contact (docs/algorithms.md §7: the proof), given an exact master position (a noisy one shifts
the bound by the error). The estimated damping is not rendered (a sampled
damper has no such bound); it keeps K^ unbiased while the slave moves, and it feeds the slave's model force.

Packets: master -> slave its measurement (x, v, a, f); slave -> master the model (K^, B^, x_e^, valid),
emitted from the state ``act`` left at k-1 (latency 0). A lost sample re-delivers the last model
(``hold``); an idle or invalid packet never removes the master's model.

Signals: ``K_wall_m``, ``x_wall_m`` (the stiffness [N/m] and wall position [m] the master renders, 0 before
a model), ``K_wall_s``, ``B_wall_s``, ``x_wall_s`` (the slave's estimates, 0 before a model), and the derived
``E_model_m`` (A(n) [J]). Metrics: ``wall_stiffness_estimate`` [N/m], ``wall_damping_estimate`` [N s/m],
``wall_position_estimate`` [m] (the last valid estimates, None without contact), ``min_model_energy``
(min A(n) [J]) and ``model_passivity_margin`` (min (A(n) + eps(n)) [J], >= 0 by §7).
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from teleop_mj.config import NonNegative, Positive, Strict
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import MEASUREMENT, CouplingSpec, Packet, Side, send_measurement
from teleop_mj.jit import njit
from teleop_mj.core.signatures import ACT, EMIT

__all__ = ["MMTConfig", "act_master", "emit_slave", "act_slave", "params", "reset", "model_energy",
           "passivity_margin", "MMT"]


class MMTConfig(Strict):
    """``architecture.type: mmt``: model-mediated teleoperation (module docstring, docs/algorithms.md §7).

    b_s [N s/m], k_s [N/m]: the slave's PD on the delayed master (as PP's C_s = b_s + k_s/s).
    feedforward: add the model's force at the commanded motion to the slave (steady state: x_s = x_m and
    f_e = the rendered force when the model is right). forgetting: the RLS factor lambda in (0, 1].
    p0: the RLS prior covariance P(0) = p0 I. min_samples: contact samples before a model is sent.
    contact_force [N]: a sample is in contact when the measured f_e exceeds it (set it above the force
    sensor's noise).
    """

    type: Literal["mmt"]
    b_s: NonNegative = 64.0
    k_s: NonNegative = 40.0
    feedforward: bool = True
    forgetting: Annotated[float, Field(gt=0, le=1)] = 1.0
    p0: Positive = 1.0e6
    min_samples: Annotated[int, Field(ge=3)] = 100
    contact_force: NonNegative = 0.5


# Entries of the sides' parameter and state vectors (names in the Side declarations below).
_P_KS, _P_BS, _P_FF, _P_LAMBDA, _P_P0, _P_NMIN, _P_FC = range(7)
_S_THETA, _S_P, _S_XPREV, _S_VPREV, _S_XC, _S_N, _S_OUT = 0, 3, 12, 13, 14, 15, 16
_M_KT, _M_XT, _M_VALIDT, _M_KR, _M_XR, _M_VALIDR = range(6)


@njit(ACT)
def act_master(k, w, p, s, meas, rx, tau, sig):
    """tau_m = -K_r max(x_m - x_r, 0), the rendered model updated only at zero penetration.

    meas = (x_m, v_m, a_m, f_h); rx = (K^, B^, x_e^, valid) sent by the slave; s = (K_t, x_t, valid_t,
    K_r, x_r, valid_r): the newest model received (target) and the one rendered; sig = (K_r, x_r).
    """
    if rx[w, 3] > 0.5:
        s[w, _M_KT] = rx[w, 0]
        s[w, _M_XT] = rx[w, 2]
        s[w, _M_VALIDT] = 1.0
    x = meas[w, 0]
    if s[w, _M_VALIDT] > 0.5 and (s[w, _M_VALIDR] < 0.5 or x <= s[w, _M_XR]):
        # No stored energy before (x <= x_r) nor after (x_r >= x): the update injects none (§7).
        s[w, _M_KR] = s[w, _M_KT]
        s[w, _M_XR] = max(s[w, _M_XT], x)
        s[w, _M_VALIDR] = 1.0
    pen = x - s[w, _M_XR]
    if s[w, _M_VALIDR] > 0.5 and pen > 0.0:
        tau[w, 0] = -s[w, _M_KR] * pen
    else:
        tau[w, 0] = 0.0
    sig[w, 0] = s[w, _M_KR]
    sig[w, 1] = s[w, _M_XR]


@njit(EMIT)
def emit_slave(k, w, p, s, meas, tx):
    """The model (K^, B^, x_e^, valid) that :func:`act_slave` left at k-1."""
    for i in range(4):
        tx[w, i] = s[w, _S_OUT + i]


@njit(ACT)
def act_slave(k, w, p, s, meas, rx, tau, sig):
    """One RLS step of the wall fit on contact samples, then the slave's PD (+ model feedforward).

    p = (k_s, b_s, feedforward, lambda, p0, min_samples, contact_force); meas = (x_s, v_s, a_s, f_e);
    rx = (x_m, v_m, a_m, f_h) delayed; s: theta (3), P (3x3, row-major), x_s(k-1), v_s(k-1), x_c, n, and
    the model to send (K^, B^, x_e^, valid); sig = (K^, B^, x_e^).
    """
    f = meas[w, 3]
    if f > p[w, _P_FC]:
        if s[w, _S_N] == 0.0:
            s[w, _S_XC] = s[w, _S_XPREV]
        phi0 = s[w, _S_XPREV] - s[w, _S_XC]
        phi1 = s[w, _S_VPREV]
        phi2 = 1.0
        lam = p[w, _P_LAMBDA]
        # RLS (docs/algorithms.md §5.2): e = y - phi'theta, g = P phi / (lambda + phi'P phi),
        # theta += g e, P = (P - g phi'P) / lambda, symmetrised.
        q0 = s[w, _S_P] * phi0 + s[w, _S_P + 1] * phi1 + s[w, _S_P + 2] * phi2
        q1 = s[w, _S_P + 3] * phi0 + s[w, _S_P + 4] * phi1 + s[w, _S_P + 5] * phi2
        q2 = s[w, _S_P + 6] * phi0 + s[w, _S_P + 7] * phi1 + s[w, _S_P + 8] * phi2
        den = lam + phi0 * q0 + phi1 * q1 + phi2 * q2
        e = f - (s[w, _S_THETA] * phi0 + s[w, _S_THETA + 1] * phi1 + s[w, _S_THETA + 2] * phi2)
        g0, g1, g2 = q0 / den, q1 / den, q2 / den
        s[w, _S_THETA] += g0 * e
        s[w, _S_THETA + 1] += g1 * e
        s[w, _S_THETA + 2] += g2 * e
        g = (g0, g1, g2)
        q = (q0, q1, q2)  # P symmetric: phi'P = q'
        for i in range(3):
            for j in range(i, 3):
                v = (s[w, _S_P + 3 * i + j] - g[i] * q[j]) / lam
                if j != i:
                    v = 0.5 * (v + (s[w, _S_P + 3 * j + i] - g[j] * q[i]) / lam)
                    s[w, _S_P + 3 * j + i] = v
                s[w, _S_P + 3 * i + j] = v
        s[w, _S_N] += 1.0
        kk = s[w, _S_THETA]
        if s[w, _S_N] >= p[w, _P_NMIN] and kk > 0.0:
            s[w, _S_OUT] = kk
            s[w, _S_OUT + 1] = max(s[w, _S_THETA + 1], 0.0)
            s[w, _S_OUT + 2] = s[w, _S_XC] - s[w, _S_THETA + 2] / kk
            s[w, _S_OUT + 3] = 1.0
    s[w, _S_XPREV] = meas[w, 0]
    s[w, _S_VPREV] = meas[w, 1]
    x_d = rx[w, 0]
    v_d = rx[w, 1]
    t = p[w, _P_KS] * (x_d - meas[w, 0]) + p[w, _P_BS] * (v_d - meas[w, 1])
    if p[w, _P_FF] > 0.5 and s[w, _S_OUT + 3] > 0.5 and x_d > s[w, _S_OUT + 2]:
        t += max(s[w, _S_OUT] * (x_d - s[w, _S_OUT + 2]) + s[w, _S_OUT + 1] * v_d, 0.0)
    tau[w, 0] = t
    sig[w, 0] = s[w, _S_OUT]
    sig[w, 1] = s[w, _S_OUT + 1]
    sig[w, 2] = s[w, _S_OUT + 2]


def params(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s): the master has no parameters (one unused entry); the slave's from :class:`MMTConfig`."""
    a = experiment.architecture
    p_s = [a.k_s, a.b_s, 1.0 if a.feedforward else 0.0, a.forgetting, a.p0, float(a.min_samples),
           a.contact_force]
    return np.zeros(1), np.array(p_s, dtype=float)


def reset(experiment, p_m, p_s, s_m, s_s, meas_m, meas_s) -> None:
    """RLS prior P(0) = p0 I, theta(0) = 0; the slave's previous sample is its initial state."""
    s_s[_S_P:_S_P + 9] = (p_s[_P_P0] * np.eye(3)).ravel()
    s_s[_S_XPREV] = meas_s[0]
    s_s[_S_VPREV] = meas_s[1]


def model_energy(x_m: np.ndarray, tau_m: np.ndarray) -> np.ndarray:
    """A(n) = -sum_{k<n} tau_m(k) (x_m(k+1) - x_m(k)) [J], (n,): the energy the master's actuator absorbed
    (exact under the zero-order hold, docs/algorithms.md §0); A(0) = 0."""
    a = np.zeros(len(x_m))
    if len(x_m) > 1:
        a[1:] = np.cumsum(-tau_m[:-1] * np.diff(x_m))
    return a


def passivity_margin(x_m: np.ndarray, tau_m: np.ndarray, k_r: np.ndarray, x_r: np.ndarray) -> np.ndarray:
    """A(n) + eps(n) [J], (n,), which §7 proves >= 0: eps(n) = sum_{k<n} K_r(k) dx_m(k)^2 / 2 over the
    samples k in contact (x_m(k) > x_r(k)) or entering it (x_m(k+1) > x_r(k))."""
    eps = np.zeros(len(x_m))
    if len(x_m) > 1:
        dx = np.diff(x_m)
        inside = (x_m[:-1] > x_r[:-1]) | (x_m[1:] > x_r[:-1])
        eps[1:] = np.cumsum(np.where(inside, 0.5 * k_r[:-1] * dx * dx, 0.0))
    return model_energy(x_m, tau_m) + eps


def _derive(signals: dict) -> dict:
    return {"E_model_m": model_energy(signals["x_m"], signals["tau_m"])}


def _metrics(experiment, signals: dict) -> dict:
    k_hat = signals["K_wall_s"]
    valid = np.flatnonzero(k_hat > 0.0)
    last = valid[-1] if len(valid) else None
    margin = passivity_margin(signals["x_m"], signals["tau_m"], signals["K_wall_m"], signals["x_wall_m"])
    return {
        "wall_stiffness_estimate": None if last is None else float(k_hat[last]),
        "wall_damping_estimate": None if last is None else float(signals["B_wall_s"][last]),
        "wall_position_estimate": None if last is None else float(signals["x_wall_s"][last]),
        "min_model_energy": float(signals["E_model_m"].min()) if len(k_hat) else 0.0,
        "model_passivity_margin": float(margin.min()) if len(k_hat) else 0.0,
    }


MMT = register(CouplingSpec(
    name="mmt",
    config=MMTConfig,
    summary="model-mediated: the slave estimates the wall (RLS), the master renders it locally",
    master=Side(emit=send_measurement, act=act_master,
                state=("K_t", "x_t", "valid_t", "K_r", "x_r", "valid_r"), signals=("K_wall_m", "x_wall_m")),
    slave=Side(emit=emit_slave, act=act_slave,
               state=("theta_k", "theta_b", "theta_c") + tuple(f"P{i}{j}" for i in range(3) for j in range(3))
               + ("x_prev", "v_prev", "x_c", "n", "K_hat", "B_hat", "x_e_hat", "valid"),
               signals=("K_wall_s", "B_wall_s", "x_wall_s")),
    packet_ms=Packet(MEASUREMENT, vector=MEASUREMENT),
    packet_sm=Packet(("K_hat", "B_hat", "x_e_hat", "valid")),
    params=params,
    reset=reset,
    derived_signals=("E_model_m",),
    derive=_derive,
    metrics=_metrics,
    example={"channel": {"delay": 100}},
    max_axes=1,  # the wall model (K, B, x_e) is one-dimensional
))
