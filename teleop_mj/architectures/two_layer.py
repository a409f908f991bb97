"""The two-layer approach: a swappable transparency layer on top of an energy-tank passivity layer.

Franken, Stramigioli, Misra, Secchi, Macchelli, "Bilateral Telemanipulation With Time Delays: A Two-Layer
Approach Combining Passivity and Transparency", IEEE T-RO 27(4), 2011; seed report §6; docs/algorithms.md §3.

**Passivity layer** (one tank per side, energy in J). The actuator force tau(k-1) is held over [k-1, k)
(ZOH), so the energy that left the tank into the device over that sample is exactly (§3.1)

.. math:: \\Delta H_I(k) = \\tau(k-1)\\,\\big(q(k) - q(k-1)\\big)

and the tank balance, with the received packet :math:`H^+` and the sent packet :math:`H^-`, is

.. math:: H(k) = H(k-1) + H^+(k) - \\Delta H_I(k) - H^-(k),\\qquad H^-(k) = \\beta \\max(H_{pre}(k), 0)

The seed writes :math:`H(k)=H(k-1)+H^+(k)-\\Delta H_I(k)`; without :math:`-H^-` every packet would exist
twice, in flight and still in the sender's tank (correction, §3.1). Packets are never negative (a negative
packet would pull energy out of the other tank) and carry a sequence number: the receiver accepts the
energy of a packet only if its number is newer than the last one it accepted, so a channel that repeats or
reorders packets can lose energy (safe) but never duplicate it (§3.2).

The master's Tank Level Controller (§3.3) adds damping :math:`d = \\alpha (H_d - H_m)` for
:math:`H_m < H_d`, :math:`\\tau_{TLC} = -d\\,\\dot q_m`: the operator then does work on the master's
actuator, which enters the tank through :math:`\\Delta H_I`. ``alpha`` is in N s/(m J).

Saturation of the transparency demand :math:`\\tau_{TL}` to what the tank can pay (§3.4):

* ``predictive``: :math:`\\tau_{PL}=0` if :math:`H\\le0`; :math:`\\tau_{TL}` if
  :math:`\\tau_{TL}\\dot q T_s \\le H` (every dissipative demand passes); else :math:`H/(\\dot q T_s)`
  with the sign of :math:`\\tau_{TL}`. Then :math:`\\tau=\\mathrm{clip}(\\tau_{PL}+\\tau_{TLC},\\pm\\tau_{max})`
  (the TLC bypasses the saturation, else an empty tank could never refill). It predicts the next
  displacement as :math:`\\dot q T_s`, so H can dip slightly below 0.
* ``strict`` (:func:`strict_saturation`; docs/two_layer.md, "The strict guarantee"): a demand that opposes
  the velocity (:math:`\\tau_{TL}\\dot q < 0`) and the TLC's :math:`-d\\dot q` are dissipative and always
  pass, so empty tanks refill; any other demand is limited to
  :math:`|\\tau_{TL}| \\le H/(\\max(v_{max}, |\\dot q|) T_s)`.
  Then :math:`\\tau = \\mathrm{clip}(\\tau_{PL}+\\tau_{TLC},\\pm\\tau_{max})`. **Premise** of a sample
  (:func:`strict_premise_holds`): :math:`|\\Delta q| \\le v_{max} T_s`, and the applied dissipative part
  did no positive work (no reversal inside the sample against it; a velocity bound alone cannot tell the
  sign of the next displacement). **What holds**: H(k+1) >= 0 whenever H(k) >= 0 and the premise held
  over the sample (the limited part draws at most H(k), the dissipative part only adds); a sample whose
  premise fails overdraws by at most max(Delta H_I - H^+ - max(H, 0), 0) <= its own work, and the
  overdraws add up: H >= -``strict_deficit_bound_*`` in every sample. The metrics count those samples
  (``strict_violations``) and sum their overdraw (``strict_deficit_bound_m``, ``_s``).

What the tank uses for q: the position the side *measures* (with sensor noise, the noisy encoder reading;
a controller has nothing else). The bookkeeping identity (§3.7)
``H_m + H_s + E_flight + E_delivered_m + E_delivered_s = H_m(0) + H_s(0)`` then holds to round-off in the
tank's own accounting; the true work of the actuators (metrics ``work_m``, ``work_s``, from the true
positions) equals it exactly with ideal sensors and differs by the noise's share otherwise.

**Transparency layers** (:class:`TransparencyLayer`, remote data delayed ``channel.delay`` samples, §3.6):
:class:`PositionForce` and :class:`PositionPosition`. Any other layer with the same two methods plugs into
:class:`TwoLayer` without touching the passivity layer.

**Packets.** Energy packets depend on the tank after the received packet, so the coupling has
``latency = 1``: the packet built in ``act_*`` at k (sequence number, energy, and the side's measured
position, velocity and force at k) is emitted at k+1 on a line of ``delay - 1`` samples, and used at
k + delay. Data and energy thus share one packet per direction with the same end-to-end delay.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from teleop_mj.architectures.base import Coupling, Measurement, Packet, register
from teleop_mj.core.metrics import rms_ratio
from teleop_mj.config import NonNegative, Positive, Strict

__all__ = [
    "PassivityConfig",
    "TwoLayerPFConfig",
    "TwoLayerPPConfig",
    "TransparencyLayer",
    "PositionForce",
    "PositionPosition",
    "predictive_saturation",
    "strict_saturation",
    "strict_premise_holds",
    "strict_limit",
    "tlc_damping",
    "TankSide",
    "TwoLayer",
    "IDLE_PACKET",
    "SIGNALS",
]


#: Packet layout: (sequence number, energy [J], position [m], velocity [m/s], force [N]). Sequence -1 is
#: "nothing received yet": no energy, zero data (as the plain couplings' idle packet).
IDLE_PACKET: Packet = (-1, 0.0, 0.0, 0.0, 0.0)

#: Extra signals (energies in J go to the Energies panel, tau_* to Actuator forces).
SIGNALS = ("H_m", "H_s", "tau_m_tl", "tau_s_tl", "E_flight", "E_delivered_m", "E_delivered_s", "E_tlc")


# --------------------------------------------------------------------------------------------------------
# Configuration


class PassivityConfig(Strict):
    """The passivity layer's parameters (shared by every two-layer architecture).

    Attributes:
        alpha: TLC gain [N s/(m J)]; d = alpha (h_d - H_m) when H_m < h_d (0 disables the TLC).
        beta: fraction of its level a tank sends to the other side each sample, in [0, 1].
        h_d: TLC's desired master level [J].
        h_m0, h_s0: initial master and slave tank levels [J] (the only energy the layer may ever give out,
            besides what the TLC extracts from the operator).
        saturation: ``predictive`` or ``strict`` (module docstring).
        v_max: the strict variant's bound on |velocity| over a sample [m/s].
        tau_max: force limit on each actuator [N].
    """

    min_delay: ClassVar[int] = 1  # energy packets need latency 1 (module docstring)

    alpha: NonNegative = 0.1
    beta: Annotated[float, Field(ge=0, le=1)] = 0.01
    h_d: NonNegative = 0.5
    h_m0: NonNegative = 0.5
    h_s0: NonNegative = 0.5
    saturation: Literal["predictive", "strict"] = "predictive"
    v_max: Positive = 2.0
    tau_max: Positive = 100.0


class TwoLayerPFConfig(PassivityConfig):
    """``architecture.type: two_layer_pf``: PF transparency layer (§3.6).

    tau_TL,s = k_s (x_m(k-N) - x_s) + b_s (v_m(k-N) - v_s);  tau_TL,m = -force_gain f_e(k-N).
    Gains: k_s [N/m], b_s [N s/m], force_gain [-] (defaults as the plain ``pf``).
    """

    type: Literal["two_layer_pf"]
    b_s: NonNegative = 64.0
    k_s: NonNegative = 40.0
    force_gain: float = 1.0


class TwoLayerPPConfig(PassivityConfig):
    """``architecture.type: two_layer_pp``: PP transparency layer (§3.6).

    tau_TL,m = k_m (x_s(k-N) - x_m) + b_m (v_s(k-N) - v_m);  tau_TL,s = k_s (x_m(k-N) - x_s) + b_s (...).
    Gains [N/m], [N s/m] (defaults as the plain ``pp``).
    """

    type: Literal["two_layer_pp"]
    b_m: NonNegative = 16.0
    k_m: NonNegative = 10.0
    b_s: NonNegative = 64.0
    k_s: NonNegative = 40.0


# --------------------------------------------------------------------------------------------------------
# Transparency layers


class TransparencyLayer(ABC):
    """The top layer: the force each side *wants*, from local measurements and the delayed remote data.

    It knows nothing about energy; the passivity layer decides how much of each demand is applied.
    ``remote`` is (x, v, f) of the other side, ``channel.delay`` samples old (zeros before the first one).
    """

    @abstractmethod
    def master(self, x: float, v: float, f_h: float, remote: tuple[float, float, float]) -> float:
        """Master demand tau_TL,m [N]."""

    @abstractmethod
    def slave(self, x: float, v: float, f_e: float, remote: tuple[float, float, float]) -> float:
        """Slave demand tau_TL,s [N]."""


class PositionForce(TransparencyLayer):
    """Position to the slave, force to the master (§3.6 PF)."""

    def __init__(self, *, k_s: float, b_s: float, force_gain: float) -> None:
        self.k_s, self.b_s, self.force_gain = float(k_s), float(b_s), float(force_gain)

    def master(self, x, v, f_h, remote):
        return -self.force_gain * remote[2]

    def slave(self, x, v, f_e, remote):
        return self.k_s * (remote[0] - x) + self.b_s * (remote[1] - v)


class PositionPosition(TransparencyLayer):
    """Position to both sides: a delayed PD coupling on each (§3.6 PP)."""

    def __init__(self, *, k_m: float, b_m: float, k_s: float, b_s: float) -> None:
        self.k_m, self.b_m, self.k_s, self.b_s = float(k_m), float(b_m), float(k_s), float(b_s)

    def master(self, x, v, f_h, remote):
        return self.k_m * (remote[0] - x) + self.b_m * (remote[1] - v)

    def slave(self, x, v, f_e, remote):
        return self.k_s * (remote[0] - x) + self.b_s * (remote[1] - v)


# --------------------------------------------------------------------------------------------------------
# Passivity layer: pure laws


def predictive_saturation(tau_tl: float, h: float, v: float, dt: float) -> float:
    """Largest part of the demand ``tau_tl`` [N] the tank ``h`` [J] can pay over the next sample (§3.4).

    Predicts the next displacement as ``v dt``. Dissipative demands (tau_tl v <= 0) always pass while
    h > 0. The division only happens when tau_tl v dt > h > 0, hence v != 0.
    """
    if h <= 0.0:
        return 0.0
    power = tau_tl * v * dt  # predicted energy drawn over the next sample [J]
    if power <= h:
        return tau_tl
    return h / (v * dt)  # same sign as tau_tl, since tau_tl v > 0 here


#: Shrinks the strict bound by a few ulps' worth so that h - tau dq >= 0 survives floating-point round-off.
_STRICT_GUARD = 1.0 - 1e-12


def strict_limit(h: float, v_max: float, dt: float) -> float:
    """Bound on |tau| [N] that keeps the tank >= 0 if |v| <= v_max over the next sample (§3.4 strict).

    |tau dq| <= h / (v_max dt) * v_max dt = h, shrunk by 1e-12 relative so the inequality also holds after
    rounding.
    """
    return _STRICT_GUARD * h / (v_max * dt) if h > 0.0 else 0.0


def strict_saturation(tau_tl: float, h: float, v: float, v_max: float, dt: float) -> tuple[float, float]:
    """Strict variant (docs/algorithms.md §3.4, as corrected in docs/two_layer.md): (tau_PL, dissipative part) [N].

    A demand that opposes the velocity (tau_tl v < 0) is dissipative: it passes whole, whatever the tank,
    and is returned as the dissipative part. Any other demand (v = 0 included) is limited to
    |tau_PL| <= :func:`strict_limit` (h, max(v_max, |v|), dt) = h / (max(v_max, |v|) dt), and the
    dissipative part is 0. (Above v_max the premise is already failing; the limit then also keeps the
    predicted work |tau v| dt within h, as the predictive variant does.)
    """
    if tau_tl * v < 0.0:
        return tau_tl, tau_tl
    speed = abs(v)
    lim = strict_limit(h, speed if speed > v_max else v_max, dt)
    return (lim if tau_tl > lim else (-lim if tau_tl < -lim else tau_tl)), 0.0


def strict_premise_holds(dq: float, dissipative: float, v_max: float, dt: float) -> bool:
    """The strict guarantee's premise over one sample: |dq| <= v_max dt, and the dissipative part of the
    held force did no positive work (dissipative * dq <= 0: no reversal inside the sample against it)."""
    return abs(dq) <= v_max * dt and dissipative * dq <= 0.0


def tlc_damping(h: float, alpha: float, h_d: float) -> float:
    """TLC damping d [N s/m] = alpha (h_d - h) below the desired level h_d, else 0 (§3.3)."""
    return alpha * (h_d - h) if h < h_d else 0.0


class TankSide:
    """One side's passivity layer: tank, packet protocol, TLC, saturation and force limit.

    ``step`` is §3.5 for one side at sample k. All the bookkeeping (the side's cumulative delivered,
    sent, received and TLC energies) lives here, so the bookkeeping identity can be checked from outside.

    Args:
        h0: initial level [J].
        tlc: whether this side runs the TLC (the master only, in Franken et al.).
    """

    __slots__ = ("h", "beta", "alpha", "h_d", "strict", "v_max", "tau_max", "dt", "tlc",
                 "tau_prev", "tlc_prev", "diss_prev", "x_prev", "last_seq", "delivered", "sent", "received",
                 "tlc_energy", "violations", "violation_work", "_vdt")

    def __init__(self, *, h0: float, beta: float, saturation: str, v_max: float, tau_max: float, dt: float,
                 tlc: bool, alpha: float = 0.0, h_d: float = 0.0) -> None:
        self.h = float(h0)
        self.beta, self.alpha, self.h_d = float(beta), float(alpha), float(h_d)
        self.strict = saturation == "strict"
        self.v_max, self.tau_max, self.dt = float(v_max), float(tau_max), float(dt)
        self.tlc = bool(tlc) and alpha > 0.0
        self._vdt = self.v_max * self.dt
        self.tau_prev = 0.0  # applied force of the previous sample [N] (0 before sample 0)
        self.tlc_prev = 0.0  # the TLC's share of it [N]
        self.diss_prev = 0.0  # strict: its dissipative part (opposing v at k-1; 0 if none) [N]
        self.x_prev: float | None = None
        self.last_seq = -1
        self.delivered = 0.0  # sum of Delta H_I: net energy into the device [J]
        self.sent = 0.0
        self.received = 0.0
        self.tlc_energy = 0.0  # energy the TLC took from the device (the operator) [J], >= 0 in practice
        self.violations = 0  # strict: samples where the guarantee's premise failed (strict_premise_holds)
        self.violation_work = 0.0  # strict: sum over those samples of max(Delta H_I - H^+ - max(H, 0), 0) [J]

    def receive(self, seq: int, energy: float) -> float:
        """Energy [J] accepted from a packet: only from a packet newer than every one accepted before."""
        if seq <= self.last_seq:
            return 0.0  # repeated or reordered: dropping it can only lose energy, never duplicate it
        self.last_seq = seq
        return energy

    def step(self, x: float, v: float, seq: int, energy: float, tau_tl: float) -> tuple[float, float]:
        """Sample k: update the tank, build the outgoing packet's energy, and bound the force.

        Args:
            x, v: measured position [m] and velocity [m/s] at k.
            seq, energy: received packet's sequence number and energy [J].
            tau_tl: the transparency layer's demand [N].

        Returns:
            (tau, sent): the force to apply over [k, k+1) [N] and the energy put in the outgoing packet [J].
        """
        x_prev = x if self.x_prev is None else self.x_prev
        dq = x - x_prev
        d_hi = self.tau_prev * dq  # exact work of the held force over [k-1, k] (ZOH)
        self.delivered += d_hi
        self.tlc_energy -= self.tlc_prev * dq
        h_in = self.receive(seq, energy)
        if self.strict and (abs(dq) > self._vdt or self.diss_prev * dq > 0.0):  # premise failed
            self.violations += 1
            # The outflow beyond what the sample started with (level, if positive, and the packet received).
            over = d_hi - h_in - (self.h if self.h > 0.0 else 0.0)
            if over > 0.0:
                self.violation_work += over
        self.received += h_in
        h = self.h + h_in - d_hi
        out = self.beta * h if h > 0.0 else 0.0  # never send negative energy
        h -= out
        self.sent += out
        self.h = h

        tau_tlc = -tlc_damping(h, self.alpha, self.h_d) * v if self.tlc else 0.0
        if self.strict:
            tau_pl, diss = strict_saturation(tau_tl, h, v, self.v_max, self.dt)
            diss += tau_tlc  # the TLC's -d v opposes v: dissipative, never limited by the tank
        else:
            tau_pl, diss = predictive_saturation(tau_tl, h, v, self.dt), 0.0
        raw = tau_pl + tau_tlc
        bound = self.tau_max
        tau = bound if raw > bound else (-bound if raw < -bound else raw)
        # The TLC's (and the dissipative) share of the applied force: the clip scales the sum, so scale
        # each part alike.
        if tau == raw:
            self.tlc_prev, self.diss_prev = tau_tlc, diss
        else:
            scale = tau / raw
            self.tlc_prev, self.diss_prev = tau_tlc * scale, diss * scale
        self.tau_prev = tau
        self.x_prev = x
        return tau, out


def _side_laws(side: TankSide, other: TankSide, demand: tuple, *, master: bool):
    """``(emit, act, bind)`` of one side of :class:`TwoLayer`: its per-sample closures.

    ``act(k, meas, rx)`` is, in order: accept the packet if its sequence number is new
    (:meth:`TankSide.receive`, and the remote data with it), the transparency demand (``demand``, see
    :class:`TwoLayer`), :meth:`TankSide.step` on ``side`` inlined, the packet for k+1 and the records.
    ``bind(h, tau_tl, delivered, fourth, mask)`` sets the signal buffers (sample k at ``k & mask``); ``fourth`` gets E_tlc (master) or
    E_flight (slave, which runs after the master in every sample, so ``other`` is up to date).
    The side's constants are read from ``side`` here, once.
    """
    kind = demand[0]
    force, pd = kind == "force", kind == "pd"
    gain_x = gain_v = 0.0
    call = None
    if force:
        gain_x = demand[1]
    elif pd:
        gain_x, gain_v = demand[1], demand[2]
    else:
        call = demand[1]
    beta, alpha, h_d, tlc = side.beta, side.alpha, side.h_d, side.tlc
    strict, tau_max, dt, vdt = side.strict, side.tau_max, side.dt, side._vdt  # vdt = v_max dt
    v_max = side.v_max
    guard = _STRICT_GUARD

    # Per-sample state besides the TankSide's.
    out: Packet = IDLE_PACKET  # built by act at k, emitted at k+1 (latency 1)
    r_x = r_v = r_f = 0.0  # newest remote data accepted (zeros before the first packet)
    rec_h = rec_tl = rec_dl = rec_4 = []  # signal buffers (bind)
    mask = -1  # sample k is written at k & mask (Coupling.allocate)

    def bind(h: list, tl: list, dl: list, fourth: list, index_mask: int) -> None:
        nonlocal rec_h, rec_tl, rec_dl, rec_4, mask
        rec_h, rec_tl, rec_dl, rec_4 = h, tl, dl, fourth
        mask = index_mask

    def emit(k: int, meas: Measurement) -> Packet:
        return out

    def act(k: int, meas: Measurement, rx: Packet) -> float:
        nonlocal out, r_x, r_v, r_f
        x, v, _, f = meas
        seq = rx[0]
        if seq > side.last_seq:  # receive: older or repeated packets carry no energy, nor newer data
            side.last_seq = seq
            _, h_in, r_x, r_v, r_f = rx
        else:
            h_in = 0.0
        if force:
            tau_tl = gain_x * r_f
        elif pd:
            tau_tl = gain_x * (r_x - x) + gain_v * (r_v - v)
        else:
            tau_tl = call(x, v, f, (r_x, r_v, r_f))

        # TankSide.step
        x_prev = side.x_prev
        dq = x - (x if x_prev is None else x_prev)
        d_hi = side.tau_prev * dq  # exact work of the held force over [k-1, k] (ZOH)
        delivered = side.delivered + d_hi
        side.delivered = delivered
        tlc_energy = side.tlc_energy - side.tlc_prev * dq
        side.tlc_energy = tlc_energy
        if strict and (abs(dq) > vdt or side.diss_prev * dq > 0.0):  # premise failed
            side.violations += 1
            h_prev = side.h
            # The outflow beyond what the sample started with (level, if positive, and the packet received).
            over = d_hi - h_in - (h_prev if h_prev > 0.0 else 0.0)
            if over > 0.0:
                side.violation_work += over
        received = side.received + h_in
        side.received = received
        h = side.h + h_in - d_hi
        sent_now = beta * h if h > 0.0 else 0.0  # never send negative energy
        h -= sent_now
        sent = side.sent + sent_now
        side.sent = sent
        side.h = h
        tau_tlc = -(alpha * (h_d - h) if h < h_d else 0.0) * v if tlc else 0.0  # tlc_damping
        if strict:  # strict_saturation
            if tau_tl * v < 0.0:
                tau_pl = diss = tau_tl
            else:
                speed = v if v > 0.0 else -v
                if speed < v_max:
                    speed = v_max
                lim = guard * h / (speed * dt) if h > 0.0 else 0.0  # strict_limit(h, max(v_max, |v|), dt)
                tau_pl = lim if tau_tl > lim else (-lim if tau_tl < -lim else tau_tl)
                diss = 0.0
            diss += tau_tlc
        else:  # predictive_saturation
            if h <= 0.0:
                tau_pl = 0.0
            elif tau_tl * v * dt <= h:
                tau_pl = tau_tl
            else:
                tau_pl = h / (v * dt)
            diss = 0.0
        raw = tau_pl + tau_tlc
        tau = tau_max if raw > tau_max else (-tau_max if raw < -tau_max else raw)
        if tau == raw:
            side.tlc_prev, side.diss_prev = tau_tlc, diss
        else:
            scale = tau / raw
            side.tlc_prev, side.diss_prev = tau_tlc * scale, diss * scale
        side.tau_prev = tau
        side.x_prev = x

        out = (k, sent_now, x, v, f)
        i = k & mask
        rec_h[i] = h
        rec_tl[i] = tau_tl
        rec_dl[i] = delivered
        if master:
            rec_4[i] = tlc_energy
        else:
            # Observer only (no controller reads it): sent by either side and not yet accepted by the other,
            # including the packets waiting for emission at k+1 (and any a lossy channel dropped).
            rec_4[i] = (other.sent - received) + (sent - other.received)
        return tau

    return emit, act, bind


# --------------------------------------------------------------------------------------------------------
# The coupling


class TwoLayer(Coupling):
    """Transparency layer + per-side passivity layer; one packet (seq, energy, x, v, f) per direction.

    The per-sample laws are closures built in ``__init__`` by :func:`_side_laws` (the loop's hottest code,
    as in :class:`~teleop_mj.architectures.four_channel.FourChannel`): the transparency demand,
    :meth:`TankSide.receive`, :meth:`TankSide.step` and :func:`tlc_damping` / :func:`predictive_saturation`
    / :func:`strict_limit` are inlined with the same floating-point operations in the same order, so the
    pure forms stay the reference (the tests compare the loop with them). Where the mutable state lives:
    each side's tank and bookkeeping in its :class:`TankSide` (``self.master``, ``self.slave``, read from
    outside), and in the ``nonlocal`` variables of :func:`_side_laws` the packet to emit, the newest
    remote data accepted and the signal buffers (bound by ``allocate``).

    The shipped layers (:class:`PositionForce`, :class:`PositionPosition`, exactly those classes) are
    inlined with their gains as read at construction; any other :class:`TransparencyLayer` (subclasses
    included) is called through its bound ``master`` / ``slave`` methods.
    """

    latency: ClassVar[int] = 1
    signal_names: ClassVar[tuple[str, ...]] = SIGNALS
    chunked_signals: ClassVar[bool] = True  # the closures write sample k at k & mask

    def __init__(self, layer: TransparencyLayer, cfg: PassivityConfig, *, dt: float) -> None:
        super().__init__(dt=dt)
        self.layer = layer
        self.cfg = cfg
        self.h0 = cfg.h_m0 + cfg.h_s0
        common = dict(beta=cfg.beta, saturation=cfg.saturation, v_max=cfg.v_max, tau_max=cfg.tau_max, dt=dt)
        self.master = TankSide(h0=cfg.h_m0, tlc=True, alpha=cfg.alpha, h_d=cfg.h_d, **common)
        self.slave = TankSide(h0=cfg.h_s0, tlc=False, **common)
        # Demands: ("force", g) is tau_TL = g f_remote, ("pd", k, b) is k (x_remote - x) + b (v_remote - v),
        # ("call", fn) calls fn(x, v, f, (x_remote, v_remote, f_remote)).
        if type(layer) is PositionForce:
            demand_m: tuple = ("force", -layer.force_gain)  # -force_gain * remote[2]
            demand_s: tuple = ("pd", layer.k_s, layer.b_s)
        elif type(layer) is PositionPosition:
            demand_m, demand_s = ("pd", layer.k_m, layer.b_m), ("pd", layer.k_s, layer.b_s)
        else:
            demand_m, demand_s = ("call", layer.master), ("call", layer.slave)
        emit_m, act_m, self._bind_m = _side_laws(self.master, self.slave, demand_m, master=True)
        emit_s, act_s, self._bind_s = _side_laws(self.slave, self.master, demand_s, master=False)
        self.emit_master = emit_m  # type: ignore[method-assign]
        self.emit_slave = emit_s  # type: ignore[method-assign]
        self.act_master = act_m  # type: ignore[method-assign]
        self.act_slave = act_s  # type: ignore[method-assign]

    def allocate(self, steps: int, *, chunk: int = 0) -> None:
        super().allocate(steps, chunk=chunk)
        # The per-sample writes index these lists directly (a dict lookup each would cost ~10% of the step).
        sig, mask = self._signals, self._index_mask
        self._bind_m(sig["H_m"], sig["tau_m_tl"], sig["E_delivered_m"], sig["E_tlc"], mask)
        self._bind_s(sig["H_s"], sig["tau_s_tl"], sig["E_delivered_s"], sig["E_flight"], mask)

    @property
    def idle_master(self) -> Packet:
        return IDLE_PACKET

    @property
    def idle_slave(self) -> Packet:
        return IDLE_PACKET

    def combine(self, packets: list[Packet]) -> Packet:
        """Packets arriving in the same sample (oldest first): the newest data with the sum of the energies.

        Each packet is combined once (the channel delivers every packet at most once), so no energy is
        counted twice, and none that arrived is thrown away. A held packet keeps its sequence number and
        is therefore refused by the tank: hold never duplicates energy.
        """
        newest = packets[-1]
        return (newest[0], sum(p[1] for p in packets)) + tuple(newest[2:])

    # Class-level definitions matter: the loop skips emit/transfer for couplings that do not override
    # ``emit_*`` at class level (zero-delay passthrough). All four are replaced per instance.
    def emit_master(self, k: int, meas: Measurement) -> Packet:
        """The packet built in act_master at k-1 (latency 1)."""
        raise NotImplementedError

    def emit_slave(self, k: int, meas: Measurement) -> Packet:
        raise NotImplementedError

    def act_master(self, k: int, meas: Measurement, rx: Packet) -> float:
        raise NotImplementedError

    def act_slave(self, k: int, meas: Measurement, rx: Packet) -> float:
        raise NotImplementedError

    def metrics(self, signals: dict[str, np.ndarray]) -> dict[str, float]:
        """Tank minima, energies at the end of the run, bookkeeping residual and force ratios.

        ``work_m``/``work_s`` are the true actuator work sum_k tau(k) (x(k+1) - x(k)) over the recorded
        samples (last one excluded: its end position is not recorded), from the true positions.
        ``tau_ratio_*`` = RMS(tau) / RMS(tau_tl): how much of the transparency demand was applied.
        ``strict_violations``: samples (both sides) where the strict guarantee's premise failed;
        ``strict_deficit_bound_*`` [J]: the sum over that side's such samples of the outflow beyond what the
        sample started with, max(Delta H_I - H^+ - max(H, 0), 0) (each at most the sample's work); with
        ``strict`` the side's tank never fell below minus it. Both 0 for ``predictive``.
        """
        h_m, h_s = signals["H_m"], signals["H_s"]
        if not len(h_m):
            return {}
        e_del = signals["E_delivered_m"] + signals["E_delivered_s"]
        residual = h_m + h_s + signals["E_flight"] + e_del - self.h0

        def work(tau, x):
            return float(np.dot(tau[:-1], np.diff(x)))

        return {
            "min_tank_m": float(h_m.min()),
            "min_tank_s": float(h_s.min()),
            "E_delivered_m": float(signals["E_delivered_m"][-1]),
            "E_delivered_s": float(signals["E_delivered_s"][-1]),
            "E_delivered": float(e_del[-1]),
            "E_tlc": float(signals["E_tlc"][-1]),
            "E_initial": float(self.h0),
            "max_bookkeeping_error": float(np.max(np.abs(residual))),
            "work_m": work(signals["tau_m"], signals["x_m"]),
            "work_s": work(signals["tau_s"], signals["x_s"]),
            "tau_ratio_m": rms_ratio(signals["tau_m"], signals["tau_m_tl"]),
            "tau_ratio_s": rms_ratio(signals["tau_s"], signals["tau_s_tl"]),
            "strict_violations": int(self.master.violations + self.slave.violations),
            "strict_deficit_bound_m": float(self.master.violation_work),
            "strict_deficit_bound_s": float(self.slave.violation_work),
        }


# --------------------------------------------------------------------------------------------------------
# Registry

# Representative run: the seed's contact sine with its 10-sample delay, with enough energy in the tanks
# for the slave to follow (PF does not harvest energy from the operator in free motion).
_EXAMPLE = {"channel": {"delay": 10}}


@register("two_layer_pf", config=TwoLayerPFConfig, summary="two-layer (Franken 2011): PF over energy tanks",
          example={**_EXAMPLE, "architecture": {"type": "two_layer_pf", "h_m0": 20.0, "h_s0": 20.0}})
def _two_layer_pf(experiment) -> TwoLayer:
    a = experiment.architecture
    return TwoLayer(PositionForce(k_s=a.k_s, b_s=a.b_s, force_gain=a.force_gain), a, dt=experiment.sim.dt)


@register("two_layer_pp", config=TwoLayerPPConfig, summary="two-layer (Franken 2011): PP over energy tanks",
          example={**_EXAMPLE, "architecture": {"type": "two_layer_pp", "h_m0": 20.0, "h_s0": 20.0}})
def _two_layer_pp(experiment) -> TwoLayer:
    a = experiment.architecture
    return TwoLayer(PositionPosition(k_m=a.k_m, b_m=a.b_m, k_s=a.k_s, b_s=a.b_s), a, dt=experiment.sim.dt)
