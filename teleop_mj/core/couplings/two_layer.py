"""The two-layer approach: a swappable transparency layer on top of an energy-tank passivity layer.

Franken, Stramigioli, Misra, Secchi, Macchelli, "Bilateral Telemanipulation With Time Delays: A Two-Layer
Approach Combining Passivity and Transparency", IEEE T-RO 27(4), 2011; seed report §6; docs/algorithms.md §3;
docs/two_layer.md.

**Passivity layer** (:func:`passivity_layer`, one tank per side, energy in J). The actuator force tau(k-1)
is held over [k-1, k) (ZOH), so the energy that left the tank into the device over that sample is exactly
(§3.1)

.. math:: \\Delta H_I(k) = \\tau(k-1)\\,\\big(q(k) - q(k-1)\\big)

and the tank balance, with the received packet :math:`H^+` and the sent packet :math:`H^-`, is

.. math:: H(k) = H(k-1) + H^+(k) - \\Delta H_I(k) - H^-(k),\\qquad H^-(k) = \\beta \\max(H_{pre}(k), 0)

The seed writes :math:`H(k)=H(k-1)+H^+(k)-\\Delta H_I(k)`; without :math:`-H^-` every packet would exist
twice, in flight and still in the sender's tank (correction, §3.1). Packets are never negative (a negative
packet would pull energy out of the other tank) and carry a sequence number: the receiver accepts a packet
(its energy and its data) only if its number is newer than the last one it accepted (:func:`receive`), so a
channel that repeats or reorders packets can lose energy (safe) but never duplicate it (§3.2).

The master's Tank Level Controller (§3.3, :func:`tlc_damping`) adds damping :math:`d = \\alpha (H_d - H_m)`
for :math:`H_m < H_d`, :math:`\\tau_{TLC} = -d\\,\\dot q_m`: the operator then does work on the master's
actuator, which enters the tank through :math:`\\Delta H_I`. ``alpha`` is in N s/(m J).

Saturation of the transparency demand :math:`\\tau_{TL}` to what the tank can pay (§3.4):

* ``predictive`` (:func:`predictive_saturation`): :math:`\\tau_{PL}=0` if :math:`H\\le0`; :math:`\\tau_{TL}`
  if :math:`\\tau_{TL}\\dot q T_s \\le H` (every dissipative demand passes); else :math:`H/(\\dot q T_s)` with
  the sign of :math:`\\tau_{TL}`. Then :math:`\\tau=\\mathrm{clip}(\\tau_{PL}+\\tau_{TLC},\\pm\\tau_{max})` (the
  TLC bypasses the saturation, else an empty tank could never refill). It predicts the next displacement
  as :math:`\\dot q T_s`, so H can dip slightly below 0.
* ``strict`` (:func:`strict_saturation`; docs/two_layer.md, "The strict guarantee"): a demand that opposes
  the velocity (:math:`\\tau_{TL}\\dot q < 0`) and the TLC's :math:`-d\\dot q` are dissipative and always
  pass, so empty tanks refill; any other demand is limited to
  :math:`|\\tau_{TL}| \\le H/(\\max(v_{max}, |\\dot q|) T_s)` (:func:`strict_limit`). Then
  :math:`\\tau = \\mathrm{clip}(\\tau_{PL}+\\tau_{TLC},\\pm\\tau_{max})`. **Premise** of a sample
  (:func:`strict_premise_fails`): :math:`|\\Delta q| \\le v_{max} T_s`, and the applied dissipative part did
  no positive work (no reversal inside the sample against it; a velocity bound alone cannot tell the sign
  of the next displacement). **What holds**: H(k+1) >= 0 whenever H(k) >= 0 and the premise held over the
  sample (the limited part draws at most H(k), the dissipative part only adds); a sample whose premise
  fails overdraws by at most max(Delta H_I - H^+ - max(H, 0), 0) <= its own work, and the overdraws add
  up: H(k) >= -``strict_deficit_*``(k) in every sample. The metrics ``strict_violations`` and
  ``strict_deficit_bound_m``, ``_s`` are the final counts and sums.

What the tank uses for q: the position the side *measures* (with sensor noise, the noisy encoder reading;
a controller has nothing else). The bookkeeping identity (§3.7)
``H_m + H_s + E_flight + E_delivered_m + E_delivered_s = H_m(0) + H_s(0)`` then holds to round-off in the
tank's own accounting; the true work of the actuators (metrics ``work_m``, ``work_s``, from the true
positions) equals it exactly with ideal sensors and differs by the noise's share otherwise.

**Transparency layers** (remote data delayed ``channel.delay`` samples, §3.6): the force each side *wants*,
from its measurement and the newest remote (x, v, f) accepted (zeros before the first packet). PF:
tau_TL,m = -force_gain f_e(k-N) (:func:`act_force`), tau_TL,s = k_s (x_m(k-N) - x_s) + b_s (v_m(k-N) - v_s)
(:func:`act_pd`); PP: :func:`act_pd` on both sides. Another layer is one more ``@njit(ACT)`` law of three
lines, :func:`receive`, its demand, :func:`passivity_layer`, without touching the passivity layer.

**Packets** (:data:`PACKET`: seq, energy [J], x [m], v [m/s], f [N]). Energy packets depend on the tank
after the received packet, so the coupling has ``latency = 1``: the packet built in ``act`` at k (sequence
number k, the energy sent, and the side's measured position, velocity and force at k) is kept in the state
and emitted at k+1 (:func:`emit_packet`) on a line of ``delay - 1`` samples, and used at k + delay. Data
and energy share one packet per direction with the same end-to-end delay. ``energy`` is a summed field:
packets arriving together deliver the sum of their energies with the newest data, and a held (re-delivered)
packet carries no energy (it keeps its sequence number, so the tank would refuse it anyway).

**d task axes** (docs/algorithms.md §3.8; docs/design.md, "Axes"): one scalar tank per side; x, v, f,
the demands and the forces are d-vectors (packets carry them, with the one energy increment), the power
is tau . dq, the TLC acts on every axis, the saturations cut the energy-drawing components by one common
factor and let the others pass, the strict premise is checked per axis and tau_max clips each axis.
Per-axis gains: a number applies to every axis, a list gives one per axis (:data:`PARAMS`).

**Signals.** Each side records its tank ``H``, its demand ``tau_*_tl`` (a vector of d), the energies it delivered
(``E_delivered_*``), sent (``E_sent_*``) and accepted (``E_received_*``) so far, and the strict premise's
running counters (``strict_violations_*``: samples that failed it; ``strict_deficit_*`` [J]: their summed
overdraw); the master also ``E_tlc`` (energy the TLC took from the device). ``E_flight``, the energy sent
by either side and not (yet) accepted by the other, needs both sides' counters, so it is derived after the
run: ``(E_sent_m - E_received_s) + (E_sent_s - E_received_m)``.
"""
from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from teleop_mj.config import NonNegative, Positive, Strict
from teleop_mj.config.task import task_axes
from teleop_mj.errors import ConfigError
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import CouplingSpec, Packet, Side, layout
from teleop_mj.jit import njit
from teleop_mj.core.metrics import rms_ratio, task_force
from teleop_mj.core.signatures import ACT, EMIT

__all__ = [
    "PassivityConfig",
    "TwoLayerPFConfig",
    "TwoLayerPPConfig",
    "PACKET",
    "IDLE_PACKET",
    "PARAMS",
    "STATE",
    "SIDE_SIGNALS",
    "SIGNALS",
    "tlc_damping",
    "predictive_saturation",
    "strict_limit",
    "strict_saturation",
    "strict_dissipative",
    "strict_premise_fails",
    "receive",
    "passivity_layer",
    "emit_packet",
    "act_force",
    "act_pd",
    "side_params",
    "params_pf",
    "params_pp",
    "reset",
    "derive",
    "metrics",
    "TWO_LAYER_PF",
    "TWO_LAYER_PP",
    "predictive_vector",
    "strict_vector",
    "idle_packet",
    "state_axes",
    "check_axes",
    "PARAMS_VECTOR",
    "STATE_VECTOR",
]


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


    alpha: NonNegative = 0.1
    beta: Annotated[float, Field(ge=0, le=1)] = 0.01
    h_d: NonNegative = 0.5
    h_m0: NonNegative = 0.5
    h_s0: NonNegative = 0.5
    saturation: Literal["predictive", "strict"] = "predictive"
    v_max: Positive = 2.0
    tau_max: Positive = 100.0


#: A transparency gain given once for every task axis, or as a list of one value per axis.
PerAxisNonNegative = NonNegative | Annotated[list[NonNegative], Field(min_length=1)]


def _one_length(cfg, keys: tuple[str, ...]):
    """The config's per-axis lists (one value per task axis) must agree in length."""
    lengths = {key: len(getattr(cfg, key)) for key in keys if isinstance(getattr(cfg, key), list)}
    if len(set(lengths.values())) > 1:
        raise ValueError("per-axis lists must have one length (one value per task axis): "
                         + ", ".join(f"{key} has {n}" for key, n in lengths.items()))
    return cfg


class TwoLayerPFConfig(PassivityConfig):
    """``architecture.type: two_layer_pf``: PF transparency layer (§3.6).

    tau_TL,s = k_s (x_m(k-N) - x_s) + b_s (v_m(k-N) - v_s);  tau_TL,m = -force_gain f_e(k-N).
    Gains: k_s [N/m], b_s [N s/m], force_gain [-] (defaults as the plain ``pf``).
    """

    type: Literal["two_layer_pf"]
    b_s: PerAxisNonNegative = 64.0
    k_s: PerAxisNonNegative = 40.0
    force_gain: float | Annotated[list[float], Field(min_length=1)] = 1.0

    @model_validator(mode="after")
    def _lists_agree(self):
        return _one_length(self, ("b_s", "k_s", "force_gain"))


class TwoLayerPPConfig(PassivityConfig):
    """``architecture.type: two_layer_pp``: PP transparency layer (§3.6).

    tau_TL,m = k_m (x_s(k-N) - x_m) + b_m (v_s(k-N) - v_m);  tau_TL,s = k_s (x_m(k-N) - x_s) + b_s (...).
    Gains [N/m], [N s/m] (defaults as the plain ``pp``).
    """

    type: Literal["two_layer_pp"]
    b_m: PerAxisNonNegative = 16.0
    k_m: PerAxisNonNegative = 10.0
    b_s: PerAxisNonNegative = 64.0
    k_s: PerAxisNonNegative = 40.0

    @model_validator(mode="after")
    def _lists_agree(self):
        return _one_length(self, ("b_m", "k_m", "b_s", "k_s"))


# --------------------------------------------------------------------------------------------------------
# Layouts (data): packet, parameters, state, signals

#: Packet layout; ``energy`` [J] is an increment (summed when packets merge, zeroed when held).
PACKET = Packet(("seq", "energy", "x", "v", "f"), summed=("energy",), vector=("x", "v", "f"))
#: Sequence -1 is "nothing received yet": no energy, zero data (as the plain couplings' idle packet); d = 1.
IDLE_PACKET = (-1.0, 0.0, 0.0, 0.0, 0.0)


def idle_packet(d: int = 1) -> tuple[float, ...]:
    """:data:`IDLE_PACKET` laid out for d axes: sequence -1, no energy, zero (x, v, f)."""
    return (-1.0,) + (0.0,) * (PACKET.size(d) - 1)

#: Entries of a side's parameter vector ``p`` (:func:`side_params`): beta [-], alpha [N s/(m J)], h_d [J],
#: tlc (1: this side runs the TLC), strict (1: strict saturation), v_max [m/s], tau_max [N], dt [s],
#: vdt = v_max dt [m], the demand's gains gain_x, gain_v (:func:`act_force`: tau_TL = gain_x f_remote;
#: :func:`act_pd`: tau_TL = gain_x (x_remote - x) + gain_v (v_remote - v)), and h0 [J], the initial level.
#: gain_x and gain_v take nb entries each (:data:`PARAMS_VECTOR`): nb = 1, one gain for every task axis,
#: or nb = d, one per axis (a per-axis list in the config); the laws read nb from the row's width
#: (10 + 2 nb). The indices below are the d = 1 ones (h0 is the last entry for any nb).
PARAMS = ("beta", "alpha", "h_d", "tlc", "strict", "v_max", "tau_max", "dt", "vdt", "gain_x", "gain_v", "h0")
(P_BETA, P_ALPHA, P_H_D, P_TLC, P_STRICT, P_V_MAX, P_TAU_MAX, P_DT, P_VDT, P_GAIN_X, P_GAIN_V,
 P_H0) = range(len(PARAMS))

#: Entries of a side's state ``s``: the tank [J]; the force applied over the previous sample [N], the TLC's
#: and (strict) the dissipative share of it [N]; the measured position of the previous sample [m]; the
#: newest sequence number accepted; the running sums delivered, sent, received and TLC energy [J]; the
#: strict counters (samples whose premise failed, their overdraw [J]); the newest remote data accepted
#: (x [m], v [m/s], f [N]); and the packet to emit at the next sample (:data:`PACKET`'s fields). With d
#: task axes the names of :data:`STATE_VECTOR` take d entries each (the tank and the counters stay
#: scalars); the S_* indices are the d = 1 ones.
STATE = ("h", "tau_prev", "tlc_prev", "diss_prev", "x_prev", "last_seq", "delivered", "sent", "received",
         "tlc_energy", "violations", "violation_work", "r_x", "r_v", "r_f",
         "out_seq", "out_energy", "out_x", "out_v", "out_f")
(S_H, S_TAU_PREV, S_TLC_PREV, S_DISS_PREV, S_X_PREV, S_LAST_SEQ, S_DELIVERED, S_SENT, S_RECEIVED,
 S_TLC_ENERGY, S_VIOLATIONS, S_VIOLATION_WORK, S_R_X, S_R_V, S_R_F, S_OUT) = range(len(STATE) - 4)

#: Per-sample signals ``act`` writes, in order, with the side's suffix; the master's list has E_tlc last.
SIDE_SIGNALS = ("H", "tau_tl", "E_delivered", "E_sent", "E_received", "strict_violations", "strict_deficit")
#: The entries with one value per task axis (spec.layout): params, state, signals.
PARAMS_VECTOR = ("gain_x", "gain_v")
STATE_VECTOR = ("tau_prev", "tlc_prev", "diss_prev", "x_prev", "r_x", "r_v", "r_f", "out_x", "out_v", "out_f")
_MASTER_SIGNALS = ("H_m", "tau_m_tl", "E_delivered_m", "E_sent_m", "E_received_m", "strict_violations_m",
                   "strict_deficit_m", "E_tlc")
_SLAVE_SIGNALS = ("H_s", "tau_s_tl", "E_delivered_s", "E_sent_s", "E_received_s", "strict_violations_s",
                  "strict_deficit_s")
#: Index of E_tlc in a signal row (written only by a side that declares it: the master).
_SIG_TLC = len(SIDE_SIGNALS)  # d = 1; with d axes d + 6
#: Every extra signal of the two-layer couplings (master's, slave's, then the derived E_flight).
SIGNALS = _MASTER_SIGNALS + _SLAVE_SIGNALS + ("E_flight",)

#: Shrinks the strict bound by a few ulps' worth so that h - tau dq >= 0 survives floating-point round-off.
_STRICT_GUARD = 1.0 - 1e-12


# --------------------------------------------------------------------------------------------------------
# The laws (helpers first: eager compilation of the kernels below needs them defined)


@njit
def tlc_damping(h, alpha, h_d):
    """TLC damping d [N s/m] = alpha (h_d - h) below the desired level h_d [J], else 0 (§3.3)."""
    return alpha * (h_d - h) if h < h_d else 0.0


@njit
def predictive_saturation(tau_tl, h, v, dt):
    """Largest part of the demand ``tau_tl`` [N] the tank ``h`` [J] can pay over the next sample (§3.4).

    Predicts the next displacement as ``v dt`` [m]. Dissipative demands (tau_tl v <= 0) always pass while
    h > 0. The division only happens when tau_tl v dt > h > 0, hence v != 0; the result then has the sign
    of tau_tl.
    """
    if h <= 0.0:
        return 0.0
    if tau_tl * v * dt <= h:  # the predicted energy drawn over the next sample [J]
        return tau_tl
    return h / (v * dt)


@njit
def strict_limit(h, v_max, dt):
    """Bound on |tau| [N] that keeps the tank h [J] >= 0 if |v| <= v_max [m/s] over the next sample (§3.4).

    |tau dq| <= h / (v_max dt) * v_max dt = h, shrunk by 1e-12 relative so the inequality also holds after
    rounding.
    """
    return _STRICT_GUARD * h / (v_max * dt) if h > 0.0 else 0.0


@njit
def strict_dissipative(tau_tl, v):
    """The dissipative part [N] of the demand under strict saturation: all of it if it opposes the velocity
    (tau_tl v < 0; it then passes whole, whatever the tank), else 0."""
    return tau_tl if tau_tl * v < 0.0 else 0.0


@njit
def strict_saturation(tau_tl, h, v, v_max, dt):
    """Strict variant (docs/algorithms.md §3.4, as corrected in docs/two_layer.md): tau_PL [N].

    A demand that opposes the velocity passes whole (:func:`strict_dissipative`). Any other demand (v = 0
    included) is limited to |tau_PL| <= :func:`strict_limit` (h, max(v_max, |v|), dt). (Above v_max the
    premise is already failing; the limit then also keeps the predicted work |tau v| dt within h, as the
    predictive variant does.)
    """
    if tau_tl * v < 0.0:
        return tau_tl
    speed = abs(v)
    if speed < v_max:
        speed = v_max
    lim = strict_limit(h, speed, dt)
    return lim if tau_tl > lim else (-lim if tau_tl < -lim else tau_tl)


@njit
def strict_premise_fails(dq, dissipative, vdt):
    """True when the strict guarantee's premise failed over one sample: |dq| > vdt = v_max dt [m], or the
    dissipative part [N] of the held force did positive work (dissipative * dq > 0: a reversal inside the
    sample against it)."""
    return abs(dq) > vdt or dissipative * dq > 0.0


@njit(inline="always")
def predictive_vector(w, tau, meas, h, dt):
    """:func:`predictive_saturation` for d axes, in place on the demand ``tau[w, :d]`` [N] (docs/algorithms.md
    §3.8): the predicted draw is P = sum_i tau_i v_i dt [J]. Nothing passes if h <= 0; everything passes if
    P <= h; otherwise the components that draw energy (tau_i v_i > 0) share what the tank can pay, h plus
    the predicted inflow of the others, by one common factor, and the others pass whole (they refill the
    tank). Written per axis so that d = 1 is :func:`predictive_saturation`'s arithmetic exactly."""
    d = meas.shape[1] // 4
    if h <= 0.0:
        for i in range(d):
            tau[w, i] = 0.0
        return
    p_act = 0.0  # predicted draw of the drawing components [J]
    p_diss = 0.0  # predicted draw of the others (<= 0)
    for i in range(d):
        wi = tau[w, i] * meas[w, d + i] * dt
        if wi > 0.0:
            p_act += wi
        else:
            p_diss += wi
    if p_act + p_diss <= h:
        return
    h_act = h - p_diss  # > 0; and p_act > h_act, so every drawing component shrinks
    for i in range(d):
        v = meas[w, d + i]
        wi = tau[w, i] * v * dt
        if wi > 0.0:
            tau[w, i] = h_act * (wi / p_act) / (v * dt)


@njit(inline="always")
def strict_vector(w, tau, meas, h, v_max, dt, s, o_diss):
    """:func:`strict_saturation` for d axes, in place on ``tau[w, :d]`` [N]; the dissipative part of each axis
    goes to ``s[w, o_diss + i]`` (docs/algorithms.md §3.8). A component opposing its velocity passes whole;
    the others share the tank: axis i's limit is :func:`strict_limit` of the share h a_i / sum_j a_j,
    a_i = |tau_i| max(v_max, |v_i|), which is one common factor on them. With |dq_i| <= v_max dt on every
    axis (the premise, per axis) their work is at most h. d = 1: :func:`strict_saturation` exactly."""
    d = meas.shape[1] // 4
    total = 0.0
    for i in range(d):
        t = tau[w, i]
        v = meas[w, d + i]
        if not t * v < 0.0:
            speed = abs(v)
            if speed < v_max:
                speed = v_max
            total += abs(t) * speed
    for i in range(d):
        t = tau[w, i]
        v = meas[w, d + i]
        if t * v < 0.0:
            s[w, o_diss + i] = t
            continue
        s[w, o_diss + i] = 0.0
        speed = abs(v)
        if speed < v_max:
            speed = v_max
        # total = 0: every limited component is 0 and stays 0 whatever the limit.
        share = h * (abs(t) * speed / total) if total > 0.0 else h
        lim = strict_limit(share, speed, dt)
        tau[w, i] = lim if t > lim else (-lim if t < -lim else t)


@njit(inline="always")
def receive(w, s, rx):
    """Accept world w's received packet ``rx[w]`` (:data:`PACKET`; rx, s shaped (worlds, n), laid out for d
    axes) if its sequence number is newer than every one accepted before: store its data (x, v, f, each d
    axes) in ``s[w]`` and return its energy [J]; else return 0 (an older or repeated packet carries no
    energy, nor newer data: dropping it can only lose energy)."""
    d = (rx.shape[1] - 2) // 3
    seq = rx[w, 0]
    last = s[w, 1 + 4 * d]
    take = seq > last
    # Selects, not a branch around the stores: numba keeps reference counts on the arrays otherwise.
    s[w, 1 + 4 * d] = seq if take else last
    r_x = 8 + 4 * d
    for i in range(3 * d):  # r_x, r_v, r_f are consecutive, as x, v, f in the packet
        new = rx[w, 2 + i]
        old = s[w, r_x + i]
        s[w, r_x + i] = new if take else old
    energy = rx[w, 1]
    return energy if take else 0.0


@njit(inline="always")
def passivity_layer(k, w, p, s, meas, h_in, tau, sig):
    """§3.5 for one side at sample k, d task axes: tank update, outgoing packet, TLC, saturation and force
    limit (docs/algorithms.md §3.8 for the vector forms).

    Every array is shaped (worlds, n); only row w is read and written; d = meas.shape[1] // 4.

    Args:
        k: sample; w: world; p: (worlds, n_p) parameters (:data:`PARAMS`); s: (worlds, n_s) state
            (:data:`STATE` for d axes), updated in place.
        meas: row w is (x, v, a, f) measured at k [m, m/s, m/s^2, N], each d axes.
        h_in: energy [J] accepted from the received packet (:func:`receive`).
        tau: (worlds, d) in: the transparency layer's demand tau_TL [N]; out: the force to apply over
            [k, k+1) [N].
        sig: (worlds, n_sig) out: the side's signals (:data:`SIDE_SIGNALS` with tau_tl one per axis, then
            E_tlc if the row has room for it).
    """
    d = meas.shape[1] // 4
    # State offsets for d axes (spec.layout of STATE; the d = 1 values are the S_* constants).
    o_tau, o_tlc, o_diss, o_x = 1, 1 + d, 1 + 2 * d, 1 + 3 * d
    o_del, o_sent, o_recv, o_tlce, o_viol, o_vw = 2 + 4 * d, 3 + 4 * d, 4 + 4 * d, 5 + 4 * d, 6 + 4 * d, 7 + 4 * d
    o_out = 8 + 7 * d
    strict = p[w, P_STRICT] != 0.0
    vdt = p[w, P_VDT]
    # The exact work of the held force over [k-1, k] (ZOH), summed over the axes from 0.0 (one product
    # for d = 1, exactly), and the TLC's share; the strict premise holds only if it holds on every axis.
    d_hi = 0.0
    tlc_work = 0.0
    fails = False
    for i in range(d):
        x = meas[w, i]
        x_prev = x if k == 0 else s[w, o_x + i]  # before sample 0 no force was held: no work
        dq = x - x_prev
        d_hi += s[w, o_tau + i] * dq
        tlc_work += s[w, o_tlc + i] * dq
        if strict and strict_premise_fails(dq, s[w, o_diss + i], vdt):
            fails = True
    delivered = s[w, o_del] + d_hi
    s[w, o_del] = delivered
    tlc_energy = s[w, o_tlce] - tlc_work
    s[w, o_tlce] = tlc_energy
    h_prev = s[w, S_H]
    # The outflow beyond what the sample started with (level, if positive, and the packet received), counted
    # when the premise failed; as selects (adding 0.0 to these non-negative sums leaves them unchanged).
    over = d_hi - h_in - (h_prev if h_prev > 0.0 else 0.0)
    s[w, o_viol] += 1.0 if fails else 0.0
    s[w, o_vw] += over if (fails and over > 0.0) else 0.0
    received = s[w, o_recv] + h_in
    s[w, o_recv] = received
    h = s[w, S_H] + h_in - d_hi
    sent_now = p[w, P_BETA] * h if h > 0.0 else 0.0  # never send negative energy
    h -= sent_now
    sent = s[w, o_sent] + sent_now
    s[w, o_sent] = sent
    s[w, S_H] = h

    # The demand is recorded as asked; tau[w] then becomes the saturated part, the TLC's and the
    # dissipative shares go to their state slots (free until the end of this sample) as scratch.
    tlc = p[w, P_TLC] != 0.0
    damping = tlc_damping(h, p[w, P_ALPHA], p[w, P_H_D])
    for i in range(d):
        sig[w, 1 + i] = tau[w, i]
        v = meas[w, d + i]
        s[w, o_tlc + i] = -damping * v if tlc else 0.0
    if strict:
        strict_vector(w, tau, meas, h, p[w, P_V_MAX], p[w, P_DT], s, o_diss)
        for i in range(d):
            s[w, o_diss + i] += s[w, o_tlc + i]  # the TLC's -d v opposes v: dissipative, never limited
    else:
        predictive_vector(w, tau, meas, h, p[w, P_DT])
        for i in range(d):
            s[w, o_diss + i] = 0.0
    bound = p[w, P_TAU_MAX]
    for i in range(d):
        tau_tlc = s[w, o_tlc + i]
        raw = tau[w, i] + tau_tlc
        out = bound if raw > bound else (-bound if raw < -bound else raw)  # each actuator's limit
        # The TLC's (and the dissipative) share of the applied force: the clip scales the sum, so scale
        # each part alike.
        if out != raw:
            scale = out / raw
            s[w, o_tlc + i] = tau_tlc * scale
            s[w, o_diss + i] = s[w, o_diss + i] * scale
        s[w, o_tau + i] = out
        s[w, o_x + i] = meas[w, i]
        tau[w, i] = out

    # The packet for k+1 (latency 1): this sample's number, the energy sent, the measurement.
    s[w, o_out] = k
    s[w, o_out + 1] = sent_now
    for i in range(d):
        s[w, o_out + 2 + i] = meas[w, i]
        s[w, o_out + 2 + d + i] = meas[w, d + i]
        s[w, o_out + 2 + 2 * d + i] = meas[w, 3 * d + i]

    sig[w, 0] = h
    sig[w, d + 1] = delivered
    sig[w, d + 2] = sent
    sig[w, d + 3] = received
    sig[w, d + 4] = s[w, o_viol]
    sig[w, d + 5] = s[w, o_vw]
    if sig.shape[1] > d + 6:
        sig[w, d + 6] = tlc_energy


@njit(EMIT)
def emit_packet(k, w, p, s, meas, tx):
    """World w's packet ``tx[w]``: the one built by ``act`` at k-1 (latency 1; the idle packet at k = 0,
    from :func:`reset`)."""
    o_out = 8 + 7 * (meas.shape[1] // 4)
    for j in range(tx.shape[1]):
        tx[w, j] = s[w, o_out + j]


@njit(ACT)
def act_force(k, w, p, s, meas, rx, tau, sig):
    """Force demand per axis, tau_TL,i = gain_x,i f_remote,i (PF master: gain_x = -force_gain), then the
    passivity layer."""
    d = meas.shape[1] // 4
    nb = (p.shape[1] - 10) // 2
    st = 1 if nb > 1 else 0  # per-axis gains, or one for every axis
    h_in = receive(w, s, rx)
    r_f = 8 + 6 * d
    for i in range(d):
        tau[w, i] = p[w, P_GAIN_X + st * i] * s[w, r_f + i]
    passivity_layer(k, w, p, s, meas, h_in, tau, sig)


@njit(ACT)
def act_pd(k, w, p, s, meas, rx, tau, sig):
    """PD demand per axis, tau_TL,i = gain_x,i (x_remote,i - x_i) + gain_v,i (v_remote,i - v_i), then the
    passivity layer."""
    d = meas.shape[1] // 4
    nb = (p.shape[1] - 10) // 2
    st = 1 if nb > 1 else 0
    h_in = receive(w, s, rx)
    r_x, r_v = 8 + 4 * d, 8 + 5 * d
    for i in range(d):
        j = st * i
        tau[w, i] = (p[w, P_GAIN_X + j] * (s[w, r_x + i] - meas[w, i])
                     + p[w, P_GAIN_X + nb + j] * (s[w, r_v + i] - meas[w, d + i]))
    passivity_layer(k, w, p, s, meas, h_in, tau, sig)


# --------------------------------------------------------------------------------------------------------
# Once per run (Python)


def side_params(cfg: PassivityConfig, *, dt: float, master: bool, gain_x, gain_v=0.0) -> np.ndarray:
    """One side's ``p`` (:data:`PARAMS`) from the passivity config; the TLC runs on the master if alpha > 0.

    ``gain_x``, ``gain_v``: a number for every task axis, or per-axis sequences of one length nb (a number
    with a sequence is repeated): the row is then 10 + 2 nb long (:data:`PARAMS_VECTOR`)."""
    gx, gv = np.atleast_1d(np.asarray(gain_x, dtype=float)), np.atleast_1d(np.asarray(gain_v, dtype=float))
    nb = max(len(gx), len(gv))
    gx, gv = np.broadcast_to(gx, (nb,)), np.broadcast_to(gv, (nb,))
    p = np.zeros(len(PARAMS) + 2 * (nb - 1))
    p[P_BETA], p[P_ALPHA], p[P_H_D] = cfg.beta, cfg.alpha, cfg.h_d
    p[P_TLC] = 1.0 if master and cfg.alpha > 0.0 else 0.0
    p[P_STRICT] = 1.0 if cfg.saturation == "strict" else 0.0
    p[P_V_MAX], p[P_TAU_MAX], p[P_DT] = cfg.v_max, cfg.tau_max, dt
    p[P_VDT] = float(cfg.v_max) * float(dt)
    p[P_GAIN_X:P_GAIN_X + nb] = gx
    p[P_GAIN_X + nb:P_GAIN_X + 2 * nb] = gv
    p[-1] = cfg.h_m0 if master else cfg.h_s0
    return p


def _gain(value, scale: float = 1.0):
    """A config gain (a number or a per-axis list) times ``scale``, as side_params takes it."""
    return [scale * float(g) for g in value] if isinstance(value, list) else scale * float(value)


def params_pf(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s) of two_layer_pf: :func:`act_force` with -force_gain, :func:`act_pd` with (k_s, b_s)."""
    a, dt = experiment.architecture, experiment.sim.dt
    return (side_params(a, dt=dt, master=True, gain_x=_gain(a.force_gain, -1.0)),
            side_params(a, dt=dt, master=False, gain_x=_gain(a.k_s), gain_v=_gain(a.b_s)))


def params_pp(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s) of two_layer_pp: :func:`act_pd` on both sides, (k_m, b_m) and (k_s, b_s)."""
    a, dt = experiment.architecture, experiment.sim.dt
    return (side_params(a, dt=dt, master=True, gain_x=_gain(a.k_m), gain_v=_gain(a.b_m)),
            side_params(a, dt=dt, master=False, gain_x=_gain(a.k_s), gain_v=_gain(a.b_s)))


def state_axes(s: np.ndarray) -> int:
    """d of a state row laid out for d axes (:data:`STATE`: 10 scalars and 10 per-axis entries)."""
    return (len(s) - 10) // 10


def reset(experiment, p_m, p_s, s_m, s_s, meas_m, meas_s) -> None:
    """Initial state: each tank at its h0, nothing accepted yet, the idle packet waiting for sample 0 (rows
    laid out for d axes, d from the state's length)."""
    for p, s in ((p_m, s_m), (p_s, s_s)):
        d = state_axes(s)
        where = layout(STATE, STATE_VECTOR, d)
        s[:] = 0.0
        s[S_H] = p[-1]
        s[where["last_seq"]] = IDLE_PACKET[0]
        s[where["out_seq"].start:] = idle_packet(d)


#: The transparency gains that may be per-axis lists.
_PER_AXIS_KEYS = ("b_s", "k_s", "b_m", "k_m", "force_gain")


def check_axes(experiment, d: int) -> None:
    """ConfigError unless the per-axis gain lists of ``architecture`` (if any) have the task's d entries (for
    the engine to call once it knows d, before any work)."""
    arch = experiment.architecture
    for key in _PER_AXIS_KEYS:
        value = getattr(arch, key, None)
        if isinstance(value, list) and len(value) != d:
            raise ConfigError(f"architecture.{key}: {len(value)} per-axis values for a task of {d} axes")


def _idle(experiment) -> tuple[np.ndarray, np.ndarray]:
    packet = np.array(idle_packet(task_axes(experiment)))
    return packet, packet.copy()


def derive(signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``E_flight`` (n,) [J]: sent by either side and not (yet) accepted by the other, including the packet
    waiting for emission at k+1 and any a lossy channel dropped (observer only: no controller reads it)."""
    return {"E_flight": (signals["E_sent_m"] - signals["E_received_s"])
            + (signals["E_sent_s"] - signals["E_received_m"])}


def metrics(experiment, signals: dict[str, np.ndarray]) -> dict[str, float]:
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
    a = experiment.architecture
    h0 = a.h_m0 + a.h_s0
    e_del = signals["E_delivered_m"] + signals["E_delivered_s"]
    residual = h_m + h_s + signals["E_flight"] + e_del - h0

    def work(tau, x):
        # a plain (pairwise) sum, not np.dot: over 10 000 samples OpenBLAS splits a dot product over its
        # threads (so its last bits depend on the machine's cores) and leaves them spinning for a while
        # after it, on the core the run's recording is being compressed on
        if np.ndim(tau) == 1:
            return float(np.sum(tau[:-1] * np.diff(x)))
        return float(np.sum(tau[:-1] * np.diff(x, axis=0)))  # d axes: the power summed over the axes

    return {
        "min_tank_m": float(h_m.min()),
        "min_tank_s": float(h_s.min()),
        "E_delivered_m": float(signals["E_delivered_m"][-1]),
        "E_delivered_s": float(signals["E_delivered_s"][-1]),
        "E_delivered": float(e_del[-1]),
        "E_tlc": float(signals["E_tlc"][-1]),
        "E_initial": float(h0),
        "max_bookkeeping_error": float(np.max(np.abs(residual))),
        # the task force along the task positions (MJCF devices' tau_* are joint torques, whose columns may
        # number d as well: the phantom's 3 joints in a 3-D task)
        "work_m": work(task_force(signals, "m"), signals["x_m"]),
        "work_s": work(task_force(signals, "s"), signals["x_s"]),
        "tau_ratio_m": rms_ratio(task_force(signals, "m"), signals["tau_m_tl"]),
        "tau_ratio_s": rms_ratio(task_force(signals, "s"), signals["tau_s_tl"]),
        "strict_violations": int(signals["strict_violations_m"][-1] + signals["strict_violations_s"][-1]),
        "strict_deficit_bound_m": float(signals["strict_deficit_m"][-1]),
        "strict_deficit_bound_s": float(signals["strict_deficit_s"][-1]),
    }


# --------------------------------------------------------------------------------------------------------
# Registry

# Representative run: the seed's contact sine with its 10-sample delay, with enough energy in the tanks
# for the slave to follow (PF does not harvest energy from the operator in free motion).
_EXAMPLE = {"channel": {"delay": 10}}


def _spec(name: str, config: type, summary: str, params, act_master) -> CouplingSpec:
    return CouplingSpec(
        name=name, config=config, summary=summary,
        master=Side(emit=emit_packet, act=act_master, state=STATE, signals=_MASTER_SIGNALS,
                    vector_state=STATE_VECTOR, vector_signals=("tau_m_tl",)),
        slave=Side(emit=emit_packet, act=act_pd, state=STATE, signals=_SLAVE_SIGNALS,
                   vector_state=STATE_VECTOR, vector_signals=("tau_s_tl",)),
        packet_ms=PACKET, packet_sm=PACKET, params=params, latency=1, loss_policy="hold", idle=_idle,
        reset=reset, derived_signals=("E_flight",), derive=derive, metrics=metrics,
        example={**_EXAMPLE, "architecture": {"type": name, "h_m0": 20.0, "h_s0": 20.0}})


TWO_LAYER_PF = register(_spec("two_layer_pf", TwoLayerPFConfig, "two-layer (Franken 2011): PF over energy tanks",
                              params_pf, act_force))
TWO_LAYER_PP = register(_spec("two_layer_pp", TwoLayerPPConfig, "two-layer (Franken 2011): PP over energy tanks",
                              params_pp, act_pd))
