"""Time-domain passivity (two-port PO/PC across the delay) on top of the plain PF and PP couplings.

Ryu & Hannaford, "Time domain passivity control of haptic interfaces", IEEE T-RA 18(1), 2002 (one-port
observer/controller); Ryu, Artigas, Preusche, "A passive bilateral control scheme for a teleoperator with
time-varying communication delay", Mechatronics 20(7), 2010 (two-port across a delay: input/output energy
per port, E_in transmitted); docs/algorithms.md §4. Both recalled from the literature [LIT]; the ZOH-exact
increment and the strict variant are this project's (§4 "Which ΔE", §3.4). Details and measured figures:
docs/tdpa.md.

**Ports.** One port per actuator: the controller (transparency law + channel) does work on the master
through tau_m and on the slave through tau_s. tau(k-1) is held over [k-1, k) (ZOH, §0), so the work the
actuator did on its device over that sample is exactly

.. math:: w(k) = \\tau(k-1)\\,\\big(x(k) - x(k-1)\\big)\\quad[\\mathrm{J}]

and it is split into the port's monotone energies (§4, two-port)

.. math:: E_{out}(k) = E_{out}(k-1) + \\max(w(k), 0),\\qquad E_{in}(k) = E_{in}(k-1) + \\max(-w(k), 0).

E_out is energy the two-port delivered to the device, E_in energy the device (operator, environment,
inertia) pushed into it. The textbook sampled power -tau(k) v(k) T_s is *not* used: it misses the energy a
sampled stiff wall generates (§4 finding). x is the side's **measured** position (the noisy, quantised
encoder reading when the sensors are not ideal): the controller has nothing else. With ideal sensors it is
MuJoCo's position, and the metric ``max_true_port_violation`` recomputes the balance from the true
positions of the trace either way.

**Observer.** Each side sends its cumulative E_in with its data packet; the other side uses it N samples
later (``channel.delay``). The observer of side j at sample k, before choosing tau_j(k), is

.. math:: W_j(k) = E_{in,\\bar j}(k-N) - E_{out,j}(k)

(E_in of the other side :math:`\\bar j`; 0 before its first packet arrives). Two-port passivity across
the delay follows from :math:`W_m, W_s \\ge 0` for all k (Ryu, Artigas, Preusche 2010): the energy either
port has ever delivered is no more than what the other port had taken in N samples before.

**Controller** (series / impedance type, both sides output a force). With the budget
:math:`b = \\max(W_j(k), 0)` the applied force is the demand tau_TL of the plain law, projected onto the
forces whose *worst-case* work over the next sample fits the budget. The next displacement is
:math:`\\Delta x = v(k) T_s + e` with an unknown prediction error e, :math:`|e| \\le \\varepsilon`:

.. math:: \\tau(k) = \\arg\\min_{\\tau}\\ |\\tau - \\tau_{TL}|\\quad\\text{s.t.}\\quad
          \\tau\\,v(k)T_s + |\\tau|\\,\\varepsilon \\le b

a closed interval around 0, so the result is tau_TL clipped to it (:func:`pc_force`). Two variants
(``pc``):

* ``predictive``: :math:`\\varepsilon = 0`, i.e. :math:`\\Delta x \\approx v T_s` (Ryu–Hannaford's
  :math:`\\tau' = \\tau - \\alpha v`, :math:`\\alpha = -W/(T_s v^2)`, applied *before* the sample with the
  predicted work). Every demand that is predicted dissipative (tau_TL v <= 0) passes. The real work
  differs from the prediction by :math:`\\tau e`, so E_out can overshoot the received E_in (about
  :math:`|\\tau|\\,|a|T_s^2` per sample, largest where a big force meets a velocity near 0), and the
  overshoot never comes back (E_out is monotone). ``max_port_violation`` measures it.

* ``strict``: :math:`\\varepsilon = a_{max} T_s^2`. **Guarantee:** if
  :math:`|x(k+1) - x(k) - v(k)T_s| \\le a_{max}T_s^2` in every sample (in MuJoCo's Euler/implicitfast,
  :math:`x(k+1) = x(k) + v(k+1)T_s`, so this is exactly :math:`|v(k+1)-v(k)|/T_s \\le a_{max}`: the
  device's sampled acceleration stays within a_max), then :math:`w(k+1) \\le b`, and by induction from
  :math:`E_{out}(0) = 0`,

  .. math:: E_{out,j}(k) \\le E_{in,\\bar j}(k-1-N) \\le E_{in,\\bar j}(k-N)\\quad\\forall k,

  up to floating-point rounding (the bound is shrunk by :data:`STRICT_GUARD`). The metric
  ``strict_violations`` counts the samples where the assumption failed (:func:`strict_violations`, from
  the positions and velocities the observer saw); only those can break the inequality.

For either variant, from :math:`w \\le b + \\tau e - |\\tau|\\varepsilon` and induction,

.. math:: E_{out,j}(k) - E_{in,\\bar j}(k-N) \\le B_j(k) = \\sum_{i<k}
          \\max\\big(\\tau_j(i)\\,e_j(i) - |\\tau_j(i)|\\,\\varepsilon,\\ 0\\big)

(:func:`prediction_excess`, metric ``port_violation_bound``), with :math:`e(i) = x(i+1) - x(i) - v(i)T_s`;
it is 0 for ``strict`` under its assumption.

Why an acceleration bound and not the two-layer's velocity bound (|Δx| <= v_max T_s, §3.4 strict): a
velocity bound says nothing about the *sign* of Δx, so it cannot certify that any force is dissipative,
and TDPA has no initial energy (unlike a tank): with both budgets 0 at start, no force would ever be
applied. The acceleration bound certifies a force opposing a velocity with :math:`|v| T_s > \\varepsilon`
as dissipative, so the port that the operator drives takes energy in and the budgets fill.

**Transparency laws**: exactly the plain ``pf`` / ``pp`` laws, the kernels
:func:`teleop_mj.core.couplings.four_channel.act_master` / ``act_slave`` (called, not re-implemented;
they read the first 7 entries of ``p`` and the first 4 of the packet, which the layouts here keep in
front). Note for PF: with ``b_m = k_m = 0`` the master port carries only the reflected wall force, so in
free motion E_in,m = 0 and the slave gets no budget to move; give the master damping (``b_m``, e.g. the
slave's own damping) so the operator pays for the slave's motion.

**Layouts** (data of the spec, per side; j = m or s):

* packet ``(x, v, a, f, E_in)``: the side's measurement at k and its E_in(k), both known before sample
  k's receipt, so ``latency = 0`` and any delay >= 0 works. E_in is cumulative, so no field is
  ``summed``: over a lossy or jittery line the newest packet wins, and ``hold`` re-delivers the last one
  unchanged (a re-delivered cumulative energy counts nothing twice).
* parameters ``p = (B, K, M_r, B_r, K_r, C_f, C_rf, dt, eps, guard)``: the plain law's gains
  (:func:`teleop_mj.core.couplings.four_channel.params`, 7 entries in 1-D, however many its d-axis layout
  has), then the sample time [s], eps [m] and the budget factor (:data:`STRICT_GUARD` or 1), which the
  controller reads as the *last three* entries, so the plain block may grow with d.
* state ``(E_in, E_out, tau_prev, x_prev)``: the port energies [J], the force applied over the previous
  sample [N] and the position measured at the previous sample [m] (set from the initial pose by
  ``reset``); with d task axes tau_prev and x_prev take d entries each (:data:`STATE_VECTOR`).
* signals ``E_in_j, E_out_j, E_obs_j`` [J] (E_obs = W_j(k)) and ``tau_j_tl`` [N] (d entries), the pre-PC
  demand.

**d task axes** (docs/algorithms.md §4.1): the work is tau . dx, one observer per port; the controller is
:func:`pc_vector` for d >= 2, a variable damper alpha >= 0 along the port velocity (tau = tau_TL - alpha v,
alpha = (P - b)/(dt |v|^2), P = dt tau_TL . v), then for ``strict`` a scaling to the worst-case work
dt tau . v + eps |tau|; :func:`pc_force` (the same rule's closed form) for d = 1. The plain laws' d-axis
form is :mod:`.four_channel`'s (the multi-DoF engine's branch).

Metrics (:func:`metrics`): ``min_observer_m``, ``min_observer_s``, ``max_port_violation``,
``max_true_port_violation``, ``port_violation_bound``, ``E_in_m``, ``E_out_m``, ``E_in_s``, ``E_out_s``,
``tau_ratio_m``, ``tau_ratio_s``, ``strict_violations``.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from teleop_mj.core.couplings.four_channel import PFConfig, PPConfig, gains_of
from teleop_mj.config import Strict
from teleop_mj.core.couplings.four_channel import act_master as plain_act_master
from teleop_mj.core.couplings.four_channel import act_slave as plain_act_slave
from teleop_mj.core.couplings.four_channel import params as plain_params
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import MEASUREMENT, CouplingSpec, Packet, Side
from teleop_mj.jit import njit
from teleop_mj.core.metrics import rms_ratio, task_force
from teleop_mj.core.signatures import ACT, EMIT

__all__ = [
    "TdpaMixin",
    "TdpaPFConfig",
    "TdpaPPConfig",
    "pc_force",
    "pc_vector",
    "observe",
    "control",
    "STATE_VECTOR",
    "emit_master",
    "emit_slave",
    "act_master",
    "act_slave",
    "params",
    "reset",
    "metrics",
    "port_energies",
    "prediction_excess",
    "strict_violations",
    "epsilon",
    "SIGNALS",
    "PACKET",
    "STATE",
    "PARAMS",
    "STRICT_GUARD",
    "TDPA_PF",
    "TDPA_PP",
]

#: Extra signals: port energies [J] and observers [J] (Energies panel), pre-PC demands [N] (Actuator panel).
SIGNALS = ("E_in_m", "E_out_m", "E_in_s", "E_out_s", "E_obs_m", "E_obs_s", "tau_m_tl", "tau_s_tl")

#: The packet each side sends: its measurement and its cumulative E_in [J] (nothing summed: see above).
PACKET = Packet(MEASUREMENT + ("E_in",), vector=MEASUREMENT)
#: Each side's state entries (all 0 but x_prev before sample 0).
STATE = ("E_in", "E_out", "tau_prev", "x_prev")
#: Each side's parameters: the plain law's 7 gains first (read by the four-channel kernels), then the PC's.
PARAMS = ("B", "K", "M_r", "B_r", "K_r", "C_f", "C_rf", "dt", "eps", "guard")

# Indices into the layouts above (module constants: numba freezes them, which is what they are).
_E_IN, _E_OUT, _TAU_PREV, _X_PREV = 0, 1, 2, 3  # d = 1; with d axes tau_prev and x_prev take d each
#: The state entries with one value per task axis (spec.layout).
STATE_VECTOR = ("tau_prev", "x_prev")

#: The strict budget is shrunk by this factor so w <= b survives the rounding of the running sums.
STRICT_GUARD = 1.0 - 1e-12


class TdpaMixin(Strict):
    """The passivity controller's keys (shared by ``tdpa_pf`` and ``tdpa_pp``).

    Attributes:
        pc: ``predictive`` (epsilon = 0) or ``strict`` (epsilon = a_max dt^2); module docstring.
        a_max: the strict variant's bound on the device's sampled acceleration |v(k+1) - v(k)| / dt
            [m/s^2] (equivalently on the displacement prediction error, a_max dt^2 [m]).
    """

    pc: Literal["predictive", "strict"] = "predictive"
    a_max: Annotated[float, Field(gt=0)] = 200.0


class TdpaPFConfig(TdpaMixin, PFConfig):
    """``architecture.type: tdpa_pf``: the plain PF law (keys of ``pf``) under the two-port PO/PC."""

    type: Literal["tdpa_pf"]  # type: ignore[assignment]


class TdpaPPConfig(TdpaMixin, PPConfig):
    """``architecture.type: tdpa_pp``: the plain PP law (keys of ``pp``) under the two-port PO/PC."""

    type: Literal["tdpa_pp"]  # type: ignore[assignment]


# --------------------------------------------------------------------------------------------------------
# The per-sample laws (helpers first: the ACT/EMIT kernels are compiled eagerly and must find them defined)


@njit(inline="always")
def pc_force(tau_tl, budget, v, dt, eps):
    """The series PC: the force closest to ``tau_tl`` whose worst-case work fits the budget (one axis).

    Args:
        tau_tl: demand of the transparency law [N].
        budget: observer W(k) = E_in,other(k-N) - E_out(k) [J] (negative after a predictive overshoot).
        v: measured velocity [m/s]; dt: sample time [s].
        eps: bound on |x(k+1) - x(k) - v dt| [m] (0: predictive).

    Returns:
        tau [N] with tau v dt + |tau| eps <= max(budget, 0) (module docstring); tau = tau_tl when it fits.
    """
    b = budget if budget > 0.0 else 0.0
    vdt = v * dt
    den_p = vdt + eps  # worst-case work per newton of a positive force
    den_n = eps - vdt  # ... of a negative force
    # "Clip only when certainly over budget", so a NaN demand or velocity stays NaN (and the run's bounds
    # catch it) instead of being turned into a finite force. Written with selects and unconditional
    # divisions (by 1 when unused): the laws inline it into array code, where a division under a branch
    # keeps numba's reference counts on the arrays (~0.1 us per call, measured).
    pos = (tau_tl > 0.0) & (den_p > 0.0) & (tau_tl * den_p > b)  # & of booleans: no branches
    neg = (tau_tl < 0.0) & (den_n > 0.0) & (-tau_tl * den_n > b)
    q_p = b / (den_p if pos else 1.0)
    q_n = -b / (den_n if neg else 1.0)
    return q_p if pos else (q_n if neg else tau_tl)


@njit(inline="always")
def pc_vector(w, tau, meas, budget, dt, eps):
    """The series PC in d >= 2 axes, in place on the demand ``tau[w, :d]`` [N] (docs/algorithms.md §4.1).

    1. A variable damper along the port velocity (Ryu–Hannaford's series PC with v^2 -> |v|^2): with the
       predicted work P = dt tau_TL . v and b = max(budget, 0), if P > b then
       tau = tau_TL - alpha v, alpha = (P - b) / (dt |v|^2) >= 0, so dt tau . v = b. This is the projection
       of tau_TL onto {tau : dt tau . v <= b}: the smallest change, along v only.
    2. ``strict`` (eps > 0): the worst-case work over |x(k+1) - x(k) - v dt| <= eps (Euclidean) is
       W = dt tau . v + eps |tau|; if W > b the force is scaled by b / W (W is homogeneous in tau).

    With d = 1 the two steps give :func:`pc_force`'s clip (the laws call that closed form at d = 1, so
    1-DoF results are unchanged). A NaN demand or velocity stays NaN.
    """
    d = meas.shape[1] // 4
    b = budget if budget > 0.0 else 0.0
    power = 0.0
    speed2 = 0.0
    for i in range(d):
        v = meas[w, d + i]
        power += tau[w, i] * v
        speed2 += v * v
    power *= dt
    # Selects and unconditional divisions rather than branches or calls around the array updates: numba
    # keeps reference counts on the arrays otherwise (~0.1 us per law call, measured). alpha = 0 and
    # scale = 1 leave the force unchanged, exactly (for finite velocities).
    acts = (power > b) & (speed2 > 0.0)
    alpha = (power - b if acts else 0.0) / (dt * speed2 if acts else 1.0)  # 0 / 1 = 0 when idle
    work = 0.0
    norm2 = 0.0
    for i in range(d):
        t = tau[w, i] - alpha * meas[w, d + i]
        tau[w, i] = t
        work += t * meas[w, d + i]
        norm2 += t * t
    work = work * dt + eps * math.sqrt(norm2)
    over = (eps > 0.0) & (work > b)
    scale = (b if over else 1.0) / (work if over else 1.0)  # 1 / 1 = 1 when within the budget
    for i in range(d):
        tau[w, i] = tau[w, i] * scale


@njit(inline="always")
def observe(w, s, meas):
    """The observer's port bookkeeping at sample k: work = tau(k-1) . (x(k) - x(k-1)) [J] (summed over the d
    axes from 0.0: one product for d = 1) into E_out (work > 0) or E_in (work <= 0), then x_prev = x [m].
    ``s``: (worlds, 2 + 2 d) states (:data:`STATE`), row ``w`` updated in place; ``meas``: (worlds, 4 d)
    measurements, row w's positions are the first d entries."""
    d = meas.shape[1] // 4
    work = 0.0
    for i in range(d):
        x = meas[w, i]
        work += s[w, _TAU_PREV + i] * (x - s[w, _TAU_PREV + d + i])  # exact under the ZOH
        s[w, _TAU_PREV + d + i] = x
    # Both running sums take their part, the other part being exactly 0.0 (the same numbers as an if/else;
    # written as selects, because array stores under branches after a loop defeat numba's reference-count
    # pruning, ~0.1 us per call: measured).
    out = work if work > 0.0 else 0.0
    s[w, _E_OUT] += out
    s[w, _E_IN] -= work - out


@njit(inline="always")
def control(w, p, s, meas, rx, tau, sig):
    """World w's PC on the demand already in ``tau[w, :d]``: W = rx E_in - E_out, the budget W guard, then
    :func:`pc_force` (d = 1) or :func:`pc_vector` (d >= 2); keeps tau for the next observer step and writes
    the side's signals (E_in, E_out, E_obs, tau_tl[d]). Arrays (worlds, n) as the ACT law's; only row
    ``w`` is read and written. The PC's parameters (dt, eps, guard) are the last three entries of ``p``,
    whatever the length of the transparency law's own block in front of them."""
    d = meas.shape[1] // 4
    n = p.shape[1]
    dt = p[w, n - 3]
    eps = p[w, n - 2]
    obs = rx[w, 4 * d] - s[w, _E_OUT]  # W_j(k) = E_in,other(k-N) - E_out,j(k)
    budget = obs * p[w, n - 1]
    for i in range(d):
        sig[w, 3 + i] = tau[w, i]
    one = pc_force(tau[w, 0], budget, meas[w, d], dt, eps)  # the d = 1 closed form (used only for d = 1)
    pc_vector(w, tau, meas, budget, dt, eps)  # d = 1: the same value but other rounding, replaced below
    cur = tau[w, 0]
    tau[w, 0] = one if d == 1 else cur
    for i in range(d):
        s[w, _TAU_PREV + i] = tau[w, i]
    sig[w, 0] = s[w, _E_IN]
    sig[w, 1] = s[w, _E_OUT]
    sig[w, 2] = obs


@njit(inline="always")
def _send(w, s, meas, tx):
    """tx[w] = (meas[w], E_in): the measurement (4 d entries) and the side's cumulative E_in [J]."""
    n = meas.shape[1]
    for i in range(n):
        tx[w, i] = meas[w, i]
    tx[w, n] = s[w, _E_IN]


@njit(EMIT)
def emit_master(k, w, p, s, meas, tx):
    """Observer step on the measured x_m(k), then the packet (x_m, v_m, a_m, f_h, E_in,m(k)) into
    ``tx[w]`` (each measurement d axes)."""
    observe(w, s, meas)
    _send(w, s, meas, tx)


@njit(EMIT)
def emit_slave(k, w, p, s, meas, tx):
    """Observer step on the measured x_s(k), then the packet (x_s, v_s, a_s, f_e, E_in,s(k)) into
    ``tx[w]`` (each measurement d axes)."""
    observe(w, s, meas)
    _send(w, s, meas, tx)


@njit(ACT)
def act_master(k, w, p, s, meas, rx, tau, sig):
    """tau_m = PC(tau_m,TL, W_m, v_m): the plain PF/PP master law (:mod:`.four_channel`) under the PC.

    Row w of: p = :data:`PARAMS`; meas = (x_m, v_m, a_m, f_h); rx = (x_s, v_s, a_s, f_e, E_in,s) delayed;
    sig = (E_in_m, E_out_m, E_obs_m, tau_m_tl[d]).
    """
    plain_act_master(k, w, p, s, meas, rx, tau, sig)
    control(w, p, s, meas, rx, tau, sig)


@njit(ACT)
def act_slave(k, w, p, s, meas, rx, tau, sig):
    """tau_s = PC(tau_s,TL, W_s, v_s): the plain PF/PP slave law (:mod:`.four_channel`) under the PC.

    Row w of: p = :data:`PARAMS`; meas = (x_s, v_s, a_s, f_e); rx = (x_m, v_m, a_m, f_h, E_in,m) delayed;
    sig = (E_in_s, E_out_s, E_obs_s, tau_s_tl[d]).
    """
    plain_act_slave(k, w, p, s, meas, rx, tau, sig)
    control(w, p, s, meas, rx, tau, sig)


# --------------------------------------------------------------------------------------------------------
# Once per run: parameters, initial state, metrics


def epsilon(experiment) -> float:
    """The PC's bound on the displacement prediction error [m]: a_max dt^2 (strict), 0 (predictive)."""
    arch, dt = experiment.architecture, experiment.sim.dt
    return arch.a_max * dt * dt if arch.pc == "strict" else 0.0


def _plain(experiment):
    """The experiment with its architecture replaced by the plain law's config (to reuse ``gains_of``)."""
    arch = experiment.architecture
    plain_cls, plain_type = (PFConfig, "pf") if arch.type == "tdpa_pf" else (PPConfig, "pp")
    fields = {name: getattr(arch, name) for name in plain_cls.model_fields if name != "type"}
    plain = plain_cls.model_validate({"type": plain_type, **fields})
    return experiment.model_copy(update={"architecture": plain})


def params(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s), each (10,) float64 in the :data:`PARAMS` layout: the plain law's gains, dt, eps, guard."""
    p_m, p_s = plain_params(_plain(experiment))
    pc = [experiment.sim.dt, epsilon(experiment),
          STRICT_GUARD if experiment.architecture.pc == "strict" else 1.0]
    return np.concatenate([p_m, pc]), np.concatenate([p_s, pc])


def reset(experiment, p_m, p_s, s_m, s_s, meas_m, meas_s) -> None:
    """Both observers start at the initial pose with no energy and no force applied before sample 0 (rows
    laid out for d axes, d from the state's length 2 + 2 d)."""
    for s, meas in ((s_m, meas_m), (s_s, meas_s)):
        d = (len(s) - 2) // 2
        s[:] = 0.0
        s[_TAU_PREV + d:_TAU_PREV + 2 * d] = meas[0:d]


def _dot_axes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a . b of (n, d) arrays, accumulated from 0.0 in axis order as the observer does."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[1]):
        out = out + a[:, i] * b[:, i]
    return out


def port_energies(tau: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(E_in, E_out) [J] per sample k of a port, from applied forces tau [N] and positions x [m], (n,) or
    (n, d) (the work summed over the axes).

    Sample k holds the energy up to x(k): w(k) = tau(k-1) . (x(k) - x(k-1)), w(0) = 0 (as the observer).
    """
    if np.ndim(tau) == 1:
        w = np.concatenate([[0.0], tau[:-1] * np.diff(x)])
    else:
        w = np.concatenate([[0.0], _dot_axes(tau[:-1], np.diff(x, axis=0))])
    return np.cumsum(np.maximum(-w, 0.0)), np.cumsum(np.maximum(w, 0.0))


def prediction_excess(tau: np.ndarray, x: np.ndarray, v: np.ndarray, *, dt: float, eps: float) -> np.ndarray:
    """B(k) = sum_{j<k} max(tau(j) . e(j) - |tau(j)| eps, 0) [J], e(j) = x(j+1) - x(j) - v(j) dt [m].

    The PC bounds tau(j) . v(j) dt + |tau(j)| eps by the budget, so the real work exceeds the budget by at
    most tau . e - |tau| eps; summing, E_out(k) - E_in,other(k-N) <= B(k) for either variant (module
    docstring). Arrays (n,) or (n, d) (|tau| the Euclidean norm) of the forces applied, positions and
    velocities the observer saw.
    """
    if np.ndim(tau) == 1:
        e = np.diff(x) - v[:-1] * dt
        step = np.maximum(tau[:-1] * e - np.abs(tau[:-1]) * eps, 0.0)
    else:
        e = np.diff(x, axis=0) - v[:-1] * dt
        step = np.maximum(_dot_axes(tau[:-1], e) - np.linalg.norm(tau[:-1], axis=1) * eps, 0.0)
    return np.concatenate([[0.0], np.cumsum(step)])


def strict_violations(x: np.ndarray, v: np.ndarray, x0, *, dt: float, eps: float) -> int:
    """Samples k where the strict assumption failed: |x(k) - x(k-1) - v(k-1) dt| > eps (the Euclidean norm
    over the axes for (n, d) arrays).

    Args:
        x, v: (n,) or (n, d) positions [m] and velocities [m/s] the observer saw (the measured ones).
        x0: the position the observer started from [m] (the initial pose, ``reset``; (d,) for d axes); at
            k = 0 the previous position is x0 and the predicted displacement 0.
        dt: sample time [s]; eps: the bound [m] (a_max dt^2).
    """
    if not len(x):
        return 0
    if np.ndim(x) == 1:
        prev = np.concatenate([[float(x0)], x[:-1]])
        pred = np.concatenate([[0.0], v[:-1] * dt])
        return int(np.count_nonzero(np.abs(x - prev - pred) > eps))
    prev = np.concatenate([np.reshape(x0, (1, -1)), x[:-1]])
    pred = np.concatenate([np.zeros((1, x.shape[1])), v[:-1] * dt])
    return int(np.count_nonzero(np.linalg.norm(x - prev - pred, axis=1) > eps))


def metrics(experiment, signals: dict[str, np.ndarray]) -> dict:
    """Observer minima, the port inequality, its bound, and how much the PC changed the demands.

    ``max_port_violation`` = max over k and both ports of E_out,side(k) - E_in,other(k-N) [J] from the
    observer; <= 0 (up to rounding) means the invariant held. At k = 0 both are 0, so it is >= 0.
    ``max_true_port_violation``: the same from the true positions and applied forces of the trace
    (equal to the observer's with ideal sensors; None over a channel that is not ideal, whose delays
    vary). ``port_violation_bound``: max over the ports of :func:`prediction_excess` at the end of the
    run, a bound on the violation (module docstring): 0 for the strict variant whenever its assumption
    held. ``strict_violations``: samples, both sides, where the strict assumption failed
    (:func:`strict_violations`; 0 for predictive). ``E_*``: final port energies [J]. ``tau_ratio_*`` =
    RMS(tau) / RMS(tau_tl): how much of the transparency demand was applied.
    """
    obs_m, obs_s = signals["E_obs_m"], signals["E_obs_s"]
    if not len(obs_m):
        return {}
    dt, eps = experiment.sim.dt, epsilon(experiment)
    # The observer's work is in the task space: the task force along the task positions (the joint torques
    # of MJCF devices, tau_m/tau_s, do the same work along q but are not what the PC limited).
    true_m = port_energies(task_force(signals, "m"), signals["x_m"])
    true_s = port_energies(task_force(signals, "s"), signals["x_s"])

    def violation(out, e_in_other, n):
        rx = np.concatenate([np.zeros(min(n, len(out))), e_in_other[: max(len(out) - n, 0)]])
        return float(np.max(out - rx))

    ch = experiment.channel
    if ch.ideal:
        d_ms, d_sm = ch.delays  # the master's output is bounded by the slave's input d_sm samples ago
        true_violation = max(violation(true_m[1], true_s[0], d_sm), violation(true_s[1], true_m[0], d_ms))
    else:
        true_violation = None  # over a varying channel only the observer's own check is meaningful

    def seen(side):
        # what the observer used: the measured position and velocity
        return (signals.get(f"x_{side}_meas", signals[f"x_{side}"]),
                signals.get(f"v_{side}_est", signals[f"v_{side}"]))

    def excess(side):
        x, v = seen(side)
        return float(prediction_excess(task_force(signals, side), x, v, dt=dt, eps=eps)[-1])

    count = 0
    if experiment.architecture.pc == "strict":
        # The observer starts from the true initial pose (reset), the trace's first true position.
        count = sum(strict_violations(*seen(side), signals[f"x_{side}"][0], dt=dt, eps=eps)
                    for side in "ms")

    return {
        "min_observer_m": float(obs_m.min()),
        "min_observer_s": float(obs_s.min()),
        "max_port_violation": 0.0 - float(min(obs_m.min(), obs_s.min())),
        "max_true_port_violation": true_violation,
        "port_violation_bound": max(excess("m"), excess("s")),
        "E_in_m": float(signals["E_in_m"][-1]),
        "E_out_m": float(signals["E_out_m"][-1]),
        "E_in_s": float(signals["E_in_s"][-1]),
        "E_out_s": float(signals["E_out_s"][-1]),
        "tau_ratio_m": rms_ratio(task_force(signals, "m"), signals["tau_m_tl"]),
        "tau_ratio_s": rms_ratio(task_force(signals, "s"), signals["tau_s_tl"]),
        "strict_violations": int(count),
    }


# --------------------------------------------------------------------------------------------------------
# The declarations

_MASTER = Side(emit=emit_master, act=act_master, state=STATE, signals=("E_in_m", "E_out_m", "E_obs_m", "tau_m_tl"),
               vector_state=STATE_VECTOR, vector_signals=("tau_m_tl",))
_SLAVE = Side(emit=emit_slave, act=act_slave, state=STATE, signals=("E_in_s", "E_out_s", "E_obs_s", "tau_s_tl"),
              vector_state=STATE_VECTOR, vector_signals=("tau_s_tl",))


def _spec(name: str, config: type, summary: str, example: dict) -> CouplingSpec:
    # idle None: before anything arrives, zero data (as the plain couplings) and no energy.
    return CouplingSpec(name=name, config=config, summary=summary, master=_MASTER, slave=_SLAVE,
                        packet_ms=PACKET, packet_sm=PACKET, params=params, latency=0, loss_policy="hold",
                        reset=reset, metrics=metrics, example=example)


# The PF example gives the master the slave's damping: without it the master port takes in no energy in
# free motion and the slave has no budget to follow (module docstring).
TDPA_PF = register(_spec("tdpa_pf", TdpaPFConfig, "position-force with two-port time-domain passivity (Ryu et al.)",
                         {"channel": {"delay": 10}, "architecture": {"b_m": 10.0}}))
TDPA_PP = register(_spec("tdpa_pp", TdpaPPConfig, "position-position with two-port time-domain passivity (Ryu et al.)",
                         {"channel": {"delay": 10}}))
