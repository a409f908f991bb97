"""Time-domain passivity (two-port PO/PC across the delay) on top of the plain PF and PP couplings.

Ryu & Hannaford, "Time domain passivity control of haptic interfaces", IEEE T-RA 18(1), 2002 (one-port
observer/controller); Ryu, Artigas, Preusche, "A passive bilateral control scheme for a teleoperator with
time-varying communication delay", Mechatronics 20(7), 2010 (two-port across a delay: input/output energy
per port, E_in transmitted); docs/algorithms.md §4. Both recalled from the literature [LIT]; the ZOH-exact
increment and the strict variant are this project's (§4 "Which ΔE", §3.4).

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

  up to floating-point rounding (the bound is shrunk by 1e-12 relative). The coupling counts the samples
  where the assumption failed (``strict_violations``); only those can break the inequality.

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

**Transparency laws**: exactly the plain ``pf`` / ``pp`` laws of :mod:`teleop_mj.architectures.four_channel`
(their closures are reused, not re-implemented). Note for PF: with ``b_m = k_m = 0`` the master port
carries only the reflected wall force, so in free motion E_in,m = 0 and the slave gets no budget to move;
give the master damping (``b_m``, e.g. the slave's own damping) so the operator pays for the slave's motion.

**Packets**: ``(measurement, E_in)`` with the side's measurement tuple (x, v, a, f) at k and its E_in(k),
both known before sample k's receipt, so ``latency = 0`` and any delay >= 0 works.
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from teleop_mj.architectures.base import Coupling, Measurement, Packet, register
from teleop_mj.core.couplings.four_channel import PFConfig, PPConfig, gains_of  # moved; the old FourChannel is gone
from teleop_mj.core.metrics import rms_ratio
from teleop_mj.config import Strict

__all__ = [
    "TdpaMixin",
    "TdpaPFConfig",
    "TdpaPPConfig",
    "Tdpa",
    "pc_force",
    "port_work",
    "port_energies",
    "prediction_excess",
    "SIGNALS",
    "IDLE_PACKET",
    "STRICT_GUARD",
]

#: Extra signals: port energies [J] and observers [J] (Energies panel), pre-PC demands [N] (Actuator panel).
SIGNALS = ("E_in_m", "E_out_m", "E_in_s", "E_out_s", "E_obs_m", "E_obs_s", "tau_m_tl", "tau_s_tl")

#: Before anything arrives: zero data (as the plain couplings) and no energy.
IDLE_PACKET: Packet = ((0.0, 0.0, 0.0, 0.0), 0.0)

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


def port_work(tau_prev: float, x: float, x_prev: float) -> float:
    """Exact work [J] of the force tau_prev [N] held over the sample that moved the device x_prev -> x [m]."""
    return tau_prev * (x - x_prev)


def pc_force(tau_tl: float, budget: float, v: float, dt: float, eps: float) -> float:
    """The series PC: the force closest to ``tau_tl`` whose worst-case work fits the budget.

    Args:
        tau_tl: demand of the transparency law [N].
        budget: observer W(k) = E_in,other(k-N) - E_out(k) [J] (negative after a predictive overshoot).
        v: measured velocity [m/s]; dt: sample time [s].
        eps: bound on |x(k+1) - x(k) - v dt| [m] (0: predictive).

    Returns:
        tau with tau v dt + |tau| eps <= max(budget, 0) (module docstring); tau = tau_tl when it fits.
    """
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


class Tdpa(Coupling):
    """A plain coupling (:class:`FourChannel` laws) with a two-port passivity observer and controller.

    Args:
        law: the plain coupling whose ``act_master`` / ``act_slave`` give the demands tau_TL.
        pc: ``predictive`` or ``strict``; a_max: the strict bound [m/s^2]; delay: channel delay N [samples].
    """

    signal_names = SIGNALS
    chunked_signals = True  # the closures write sample k at k & mask

    def __init__(self, law: FourChannel, *, pc: str, a_max: float, delays: tuple[int, int] | None,
                 dt: float) -> None:
        super().__init__(dt=dt)
        self.law = law
        self.pc = pc
        self.delays = delays  # (master -> slave, slave -> master) [samples], None over a varying channel
        strict = pc == "strict"
        self.eps = eps = a_max * dt * dt if strict else 0.0
        guard = STRICT_GUARD if strict else 1.0
        self.violations = [0, 0]  # strict: samples per side with |dx - v dt| > eps (master, slave)
        law_m, law_s = law.act_master, law.act_slave
        dt = self.dt

        # Per-side state as closure cells of plain floats: this is the loop's hot path (see FourChannel).
        # The emit_* step is the observer (it needs only x(k) and the force of k-1); act_* is the controller.
        e_in_m = e_out_m = e_in_s = e_out_s = 0.0
        tau_pm = tau_ps = 0.0  # forces applied over the previous sample [N]
        xp_m = xp_s = 0.0  # positions at the previous sample [m] (set in reset)
        pred_m = pred_s = 0.0  # v(k-1) dt: predicted displacement, to count strict violations
        viol = self.violations
        # Signal buffers, bound once by allocate (bind_signals): no dict lookup per sample.
        s_in_m = s_out_m = s_obs_m = s_tl_m = s_in_s = s_out_s = s_obs_s = s_tl_s = []
        mask = -1  # sample k is written at k & mask (Coupling.allocate)

        def bind_signals(sig: dict[str, list[float]], index_mask: int) -> None:
            nonlocal s_in_m, s_out_m, s_obs_m, s_tl_m, s_in_s, s_out_s, s_obs_s, s_tl_s, mask
            mask = index_mask
            s_in_m, s_out_m, s_obs_m, s_tl_m = sig["E_in_m"], sig["E_out_m"], sig["E_obs_m"], sig["tau_m_tl"]
            s_in_s, s_out_s, s_obs_s, s_tl_s = sig["E_in_s"], sig["E_out_s"], sig["E_obs_s"], sig["tau_s_tl"]

        def emit_master(k: int, meas: Measurement) -> Packet:
            nonlocal e_in_m, e_out_m, xp_m
            x = meas[0]
            w = tau_pm * (x - xp_m)  # port_work: exact under the ZOH
            if w > 0.0:
                e_out_m += w
            else:
                e_in_m -= w
            if strict and abs(x - xp_m - pred_m) > eps:
                viol[0] += 1
            xp_m = x
            return (meas, e_in_m)

        def emit_slave(k: int, meas: Measurement) -> Packet:
            nonlocal e_in_s, e_out_s, xp_s
            x = meas[0]
            w = tau_ps * (x - xp_s)
            if w > 0.0:
                e_out_s += w
            else:
                e_in_s -= w
            if strict and abs(x - xp_s - pred_s) > eps:
                viol[1] += 1
            xp_s = x
            return (meas, e_in_s)

        def act_master(k: int, meas: Measurement, rx: Packet) -> float:
            nonlocal tau_pm, pred_m
            tau_tl = law_m(k, meas, rx[0])
            obs = rx[1] - e_out_m  # W_m(k) = E_in,s(k-N) - E_out,m(k)
            # pc_force inlined (~0.2 µs per call saved; the tests check the loop against pc_force).
            vdt = meas[1] * dt
            b = obs * guard if obs > 0.0 else 0.0
            tau = tau_tl
            if tau_tl > 0.0:
                den = vdt + eps
                if den > 0.0 and tau_tl * den > b:
                    tau = b / den
            elif tau_tl < 0.0:
                den = eps - vdt
                if den > 0.0 and -tau_tl * den > b:
                    tau = -b / den
            tau_pm = tau
            pred_m = vdt
            i = k & mask
            s_in_m[i] = e_in_m
            s_out_m[i] = e_out_m
            s_obs_m[i] = obs
            s_tl_m[i] = tau_tl
            return tau

        def act_slave(k: int, meas: Measurement, rx: Packet) -> float:
            nonlocal tau_ps, pred_s
            tau_tl = law_s(k, meas, rx[0])
            obs = rx[1] - e_out_s  # W_s(k) = E_in,m(k-N) - E_out,s(k)
            # pc_force inlined (~0.2 µs per call saved; the tests check the loop against pc_force).
            vdt = meas[1] * dt
            b = obs * guard if obs > 0.0 else 0.0
            tau = tau_tl
            if tau_tl > 0.0:
                den = vdt + eps
                if den > 0.0 and tau_tl * den > b:
                    tau = b / den
            elif tau_tl < 0.0:
                den = eps - vdt
                if den > 0.0 and -tau_tl * den > b:
                    tau = -b / den
            tau_ps = tau
            pred_s = vdt
            i = k & mask
            s_in_s[i] = e_in_s
            s_out_s[i] = e_out_s
            s_obs_s[i] = obs
            s_tl_s[i] = tau_tl
            return tau

        def reset(meas_m: Measurement, meas_s: Measurement) -> None:
            nonlocal xp_m, xp_s, pred_m, pred_s
            xp_m, xp_s = meas_m[0], meas_s[0]
            pred_m = pred_s = 0.0

        self.emit_master = emit_master  # type: ignore[method-assign]
        self.emit_slave = emit_slave  # type: ignore[method-assign]
        self.act_master = act_master  # type: ignore[method-assign]
        self.act_slave = act_slave  # type: ignore[method-assign]
        self.reset = reset  # type: ignore[method-assign]
        self._bind_signals = bind_signals

    @property
    def idle_master(self) -> Packet:
        return IDLE_PACKET

    @property
    def idle_slave(self) -> Packet:
        return IDLE_PACKET

    def allocate(self, steps: int, *, chunk: int = 0) -> None:
        super().allocate(steps, chunk=chunk)
        self._bind_signals(self._signals, self._index_mask)

    def act_master(self, k: int, meas: Measurement, rx: Packet) -> float:  # replaced per instance
        raise NotImplementedError

    def act_slave(self, k: int, meas: Measurement, rx: Packet) -> float:  # replaced per instance
        raise NotImplementedError

    def metrics(self, signals: dict[str, np.ndarray]) -> dict[str, float]:
        """Observer minima, the port inequality, its bound, and how much the PC changed the demands.

        ``max_port_violation`` = max over k and both ports of E_out,side(k) - E_in,other(k-N) [J] from the
        observer; <= 0 (up to rounding) means the invariant held. At k = 0 both are 0, so it is >= 0.
        ``max_true_port_violation``: the same from the true positions and applied forces of the trace
        (equal to the observer's with ideal sensors). ``port_violation_bound``: max over the ports of
        :func:`prediction_excess` at the end of the run, a bound on the violation (module docstring):
        0 for the strict variant whenever its assumption held. ``strict_violations``: samples where the
        strict assumption failed (0 for predictive). ``E_*``: final port energies [J]. ``tau_ratio_*`` =
        RMS(tau) / RMS(tau_tl): how much of the transparency demand was applied.
        """
        obs_m, obs_s = signals["E_obs_m"], signals["E_obs_s"]
        if not len(obs_m):
            return {}
        true_m = port_energies(signals["tau_m"], signals["x_m"])
        true_s = port_energies(signals["tau_s"], signals["x_s"])
        def violation(out, e_in_other, n):
            rx = np.concatenate([np.zeros(min(n, len(out))), e_in_other[: max(len(out) - n, 0)]])
            return float(np.max(out - rx))

        if self.delays is None:
            true_violation = None
        else:
            d_ms, d_sm = self.delays  # the master's output is bounded by the slave's input d_sm samples ago
            true_violation = max(violation(true_m[1], true_s[0], d_sm), violation(true_s[1], true_m[0], d_ms))

        def excess(side):
            x = signals.get(f"x_{side}_meas", signals[f"x_{side}"])  # what the observer used
            v = signals.get(f"v_{side}_est", signals[f"v_{side}"])
            return float(prediction_excess(signals[f"tau_{side}"], x, v, dt=self.dt, eps=self.eps)[-1])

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
            "tau_ratio_m": rms_ratio(signals["tau_m"], signals["tau_m_tl"]),
            "tau_ratio_s": rms_ratio(signals["tau_s"], signals["tau_s_tl"]),
            "strict_violations": int(sum(self.violations)),
        }


def port_energies(tau: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(E_in, E_out) [J] per sample k of a port, from applied forces tau (n,) [N] and positions x (n,) [m].

    Sample k holds the energy up to x(k): w(k) = tau(k-1) (x(k) - x(k-1)), w(0) = 0 (as the observer).
    """
    w = np.concatenate([[0.0], tau[:-1] * np.diff(x)])
    return np.cumsum(np.maximum(-w, 0.0)), np.cumsum(np.maximum(w, 0.0))


def prediction_excess(tau: np.ndarray, x: np.ndarray, v: np.ndarray, *, dt: float, eps: float) -> np.ndarray:
    """B(k) = sum_{j<k} max(tau(j) e(j) - |tau(j)| eps, 0) [J], e(j) = x(j+1) - x(j) - v(j) dt [m].

    The PC bounds tau(j) v(j) dt + |tau(j)| eps by the budget, so the real work exceeds the budget by at
    most tau e - |tau| eps; summing, E_out(k) - E_in,other(k-N) <= B(k) for either variant (module
    docstring). Arrays (n,) of the forces applied, positions and velocities the observer saw.
    """
    e = np.diff(x) - v[:-1] * dt
    step = np.maximum(tau[:-1] * e - np.abs(tau[:-1]) * eps, 0.0)
    return np.concatenate([[0.0], np.cumsum(step)])


def _plain(experiment, plain_cls, plain_type: str):
    """The experiment with its architecture replaced by the plain law's config (to reuse ``gains_of``)."""
    arch = experiment.architecture
    fields = {name: getattr(arch, name) for name in plain_cls.model_fields if name != "type"}
    plain = plain_cls.model_validate({"type": plain_type, **fields})
    return experiment.model_copy(update={"architecture": plain})


def _build(experiment, plain_cls, plain_type: str) -> Tdpa:
    arch, dt = experiment.architecture, experiment.sim.dt
    law = FourChannel(gains_of(_plain(experiment, plain_cls, plain_type)), dt=dt)
    ch = experiment.channel
    # The trace-side check of the port inequality needs the constant delays; over a varying channel only
    # the observer's own (received-energy) check is meaningful.
    delays = ch.delays if ch.ideal else None
    return Tdpa(law, pc=arch.pc, a_max=arch.a_max, delays=delays, dt=dt)


# The PF example gives the master the slave's damping: without it the master port takes in no energy in
# free motion and the slave has no budget to follow (module docstring).
@register("tdpa_pf", config=TdpaPFConfig, summary="position-force with two-port time-domain passivity (Ryu et al.)",
          example={"channel": {"delay": 10}, "architecture": {"b_m": 10.0}})
def _tdpa_pf(experiment) -> Tdpa:
    return _build(experiment, PFConfig, "pf")


@register("tdpa_pp", config=TdpaPPConfig, summary="position-position with two-port time-domain passivity (Ryu et al.)",
          example={"channel": {"delay": 10}})
def _tdpa_pp(experiment) -> Tdpa:
    return _build(experiment, PPConfig, "pp")
