"""Independent reference forms of the two-layer laws (docs/algorithms.md §3, docs/two_layer.md), in plain Python.

These are the pure forms the library had before the laws became compiled kernels
(:mod:`teleop_mj.core.couplings.two_layer`); they are kept here only to test the kernels against: the
saturations and the TLC as scalar functions, one side's passivity layer as :class:`TankSide` (its own
bookkeeping in attributes), the transparency layers as functions of (x, v, f, remote), and :func:`replay`,
which runs both sides and both channel directions sample by sample from a finished run's measurements,
with the former channel hooks: packets arriving together are combined (newest data, summed energy,
:func:`combine`), and a held packet is re-delivered unchanged (its energy is then refused by the tank's
sequence check).
"""
from __future__ import annotations

import numpy as np

from teleop_mj.core.engine import CHANNEL_CONSTANT

#: (seq, energy [J], x [m], v [m/s], f [N]); seq -1: nothing received yet.
IDLE_PACKET = (-1, 0.0, 0.0, 0.0, 0.0)

_STRICT_GUARD = 1.0 - 1e-12


def predictive_saturation(tau_tl: float, h: float, v: float, dt: float) -> float:
    """Largest part of ``tau_tl`` [N] the tank ``h`` [J] can pay over the next sample, predicting dq = v dt."""
    if h <= 0.0:
        return 0.0
    power = tau_tl * v * dt
    if power <= h:
        return tau_tl
    return h / (v * dt)


def strict_limit(h: float, v_max: float, dt: float) -> float:
    """|tau| [N] that keeps h >= 0 over a displacement of at most v_max dt, shrunk by 1e-12 relative."""
    return _STRICT_GUARD * h / (v_max * dt) if h > 0.0 else 0.0


def strict_saturation(tau_tl: float, h: float, v: float, v_max: float, dt: float) -> tuple[float, float]:
    """(tau_PL, dissipative part) [N]: a demand opposing v passes whole (and is the dissipative part); any
    other is limited to strict_limit(h, max(v_max, |v|), dt)."""
    if tau_tl * v < 0.0:
        return tau_tl, tau_tl
    speed = abs(v)
    lim = strict_limit(h, speed if speed > v_max else v_max, dt)
    return (lim if tau_tl > lim else (-lim if tau_tl < -lim else tau_tl)), 0.0


def strict_premise_holds(dq: float, dissipative: float, v_max: float, dt: float) -> bool:
    """|dq| <= v_max dt, and the dissipative part of the held force did no positive work."""
    return abs(dq) <= v_max * dt and dissipative * dq <= 0.0


def tlc_damping(h: float, alpha: float, h_d: float) -> float:
    """d [N s/m] = alpha (h_d - h) below h_d, else 0."""
    return alpha * (h_d - h) if h < h_d else 0.0


class TankSide:
    """One side's passivity layer (§3.5): tank, packet protocol, TLC, saturation and force limit."""

    def __init__(self, *, h0: float, beta: float, saturation: str, v_max: float, tau_max: float, dt: float,
                 tlc: bool, alpha: float = 0.0, h_d: float = 0.0) -> None:
        self.h = float(h0)
        self.beta, self.alpha, self.h_d = float(beta), float(alpha), float(h_d)
        self.strict = saturation == "strict"
        self.v_max, self.tau_max, self.dt = float(v_max), float(tau_max), float(dt)
        self.tlc = bool(tlc) and alpha > 0.0
        self._vdt = self.v_max * self.dt
        self.tau_prev = self.tlc_prev = self.diss_prev = 0.0
        self.x_prev: float | None = None
        self.last_seq = -1
        self.delivered = self.sent = self.received = self.tlc_energy = 0.0
        self.violations = 0
        self.violation_work = 0.0

    def receive(self, seq: int, energy: float) -> float:
        if seq <= self.last_seq:
            return 0.0
        self.last_seq = seq
        return energy

    def step(self, x: float, v: float, seq: int, energy: float, tau_tl: float) -> tuple[float, float]:
        """Sample k: (tau [N] held over [k, k+1), energy put in the outgoing packet [J])."""
        x_prev = x if self.x_prev is None else self.x_prev
        dq = x - x_prev
        d_hi = self.tau_prev * dq
        self.delivered += d_hi
        self.tlc_energy -= self.tlc_prev * dq
        h_in = self.receive(seq, energy)
        if self.strict and (abs(dq) > self._vdt or self.diss_prev * dq > 0.0):
            self.violations += 1
            over = d_hi - h_in - (self.h if self.h > 0.0 else 0.0)
            if over > 0.0:
                self.violation_work += over
        self.received += h_in
        h = self.h + h_in - d_hi
        out = self.beta * h if h > 0.0 else 0.0
        h -= out
        self.sent += out
        self.h = h
        tau_tlc = -tlc_damping(h, self.alpha, self.h_d) * v if self.tlc else 0.0
        if self.strict:
            tau_pl, diss = strict_saturation(tau_tl, h, v, self.v_max, self.dt)
            diss += tau_tlc
        else:
            tau_pl, diss = predictive_saturation(tau_tl, h, v, self.dt), 0.0
        raw = tau_pl + tau_tlc
        bound = self.tau_max
        tau = bound if raw > bound else (-bound if raw < -bound else raw)
        if tau == raw:
            self.tlc_prev, self.diss_prev = tau_tlc, diss
        else:
            scale = tau / raw
            self.tlc_prev, self.diss_prev = tau_tlc * scale, diss * scale
        self.tau_prev = tau
        self.x_prev = x
        return tau, out


def layers(arch) -> tuple:
    """(master demand, slave demand), each ``fn(x, v, f, remote) -> tau_TL`` [N], remote = (x, v, f)."""
    def pd(k, b):
        return lambda x, v, f, r: k * (r[0] - x) + b * (r[1] - v)

    if arch.type == "two_layer_pf":
        g = arch.force_gain
        return (lambda x, v, f, r: -g * r[2]), pd(arch.k_s, arch.b_s)
    return pd(arch.k_m, arch.b_m), pd(arch.k_s, arch.b_s)


def combine(packets: list) -> tuple:
    """Packets arriving in one sample (oldest first): the newest data with the sum of the energies."""
    newest = packets[-1]
    return (newest[0], sum(p[1] for p in packets)) + tuple(newest[2:])


class _Receiver:
    """One direction of the channel at the receiver, from the line's schedule (constant or network)."""

    def __init__(self, line) -> None:
        self.line = line
        self.last = IDLE_PACKET
        self.have = False

    def deliver(self, k: int, sent: list) -> tuple:
        line = self.line
        if line.kind == CHANNEL_CONSTANT:
            return sent[k - line.delay] if k >= line.delay else IDLE_PACKET
        due = line.src[line.ptr[k]:line.ptr[k + 1]]
        if len(due):
            self.last, self.have = combine([sent[j] for j in due]), True
            return self.last
        return self.last if (line.hold and self.have) else IDLE_PACKET


def replay(experiment, signals: dict, line_ms, line_sm) -> dict[str, np.ndarray]:
    """Both sides' laws from the measurements of a finished run: the signals the coupling should record.

    The measurements are the trace's measured signals (non-ideal sensors), or, with ideal sensors, the
    true ones with the slave's force of sample k read after sample k-1 (0 at k = 0: the slave starts off
    the wall). ``line_ms``, ``line_sm``: the run's channel lines (:class:`teleop_mj.core.channel.Line`).
    """
    a = experiment.architecture
    dt = experiment.sim.dt
    common = dict(beta=a.beta, saturation=a.saturation, v_max=a.v_max, tau_max=a.tau_max, dt=dt)
    sides = {"m": TankSide(h0=a.h_m0, tlc=True, alpha=a.alpha, h_d=a.h_d, **common),
             "s": TankSide(h0=a.h_s0, tlc=False, **common)}
    demand = dict(zip("ms", layers(a)))
    n = len(signals["t"])
    if "x_m_meas" in signals:
        meas = {"m": (signals["x_m_meas"], signals["v_m_est"], signals["f_h_meas"]),
                "s": (signals["x_s_meas"], signals["v_s_est"], signals["f_e_meas"])}
    else:
        meas = {"m": (signals["x_m"], signals["v_m"], signals["f_h"]),
                "s": (signals["x_s"], signals["v_s"], np.concatenate([[0.0], signals["f_e"][:-1]]))}
    names = ("tau", "tau_tl", "H", "E_delivered", "E_sent", "E_received", "strict_violations", "strict_deficit")
    rec = {f"{name}_{tag}": np.empty(n) for name in names for tag in "ms"}
    rec["E_tlc"], rec["E_flight"] = np.empty(n), np.empty(n)
    out = {"m": IDLE_PACKET, "s": IDLE_PACKET}
    remote = {"m": (0.0, 0.0, 0.0), "s": (0.0, 0.0, 0.0)}
    sent: dict[str, list] = {"m": [], "s": []}
    rx_of = {"m": _Receiver(line_sm), "s": _Receiver(line_ms)}  # what each side receives
    for k in range(n):
        for tag in "ms":
            sent[tag].append(out[tag])  # emitted at k: built at k-1 (latency 1)
        rx = {"m": rx_of["m"].deliver(k, sent["s"]), "s": rx_of["s"].deliver(k, sent["m"])}
        for tag in "ms":
            side = sides[tag]
            x, v, f = (float(arr[k]) for arr in meas[tag])
            packet = rx[tag]
            if packet[0] > side.last_seq:
                remote[tag] = tuple(packet[2:])
            tau_tl = demand[tag](x, v, f, remote[tag])
            tau, energy = side.step(x, v, packet[0], packet[1], tau_tl)
            out[tag] = (k, energy, x, v, f)
            for name, value in (("tau", tau), ("tau_tl", tau_tl), ("H", side.h), ("E_delivered", side.delivered),
                                ("E_sent", side.sent), ("E_received", side.received),
                                ("strict_violations", side.violations), ("strict_deficit", side.violation_work)):
                rec[f"{name}_{tag}"][k] = value
        m, s = sides["m"], sides["s"]
        rec["E_tlc"][k] = m.tlc_energy
        rec["E_flight"][k] = (m.sent - s.received) + (s.sent - m.received)
    # The library's names for the per-side signals.
    renamed = {"H_m": "H_m", "H_s": "H_s", "tau_tl_m": "tau_m_tl", "tau_tl_s": "tau_s_tl"}
    return {renamed.get(key, key): value for key, value in rec.items()}


# --------------------------------------------------------------------------------------------------------
# d task axes (docs/algorithms.md §3.8), numpy vectors (d,): one scalar tank per side, the vector power
# P = tau . dq, the TLC's -d v per axis, the saturations as common factors, the strict premise per axis.


def predictive_vector(tau_tl: np.ndarray, h: float, v: np.ndarray, dt: float) -> np.ndarray:
    """The drawing components (tau_i v_i > 0) scaled by one factor so the predicted draw tau . v dt is h;
    the others pass; nothing if h <= 0; everything if the predicted draw fits."""
    tau_tl = np.asarray(tau_tl, dtype=float)
    if h <= 0.0:
        return np.zeros_like(tau_tl)
    draw = tau_tl * v * dt
    drawing = draw > 0.0
    if draw.sum() <= h:
        return tau_tl.copy()
    factor = (h - draw[~drawing].sum()) / draw[drawing].sum()
    return np.where(drawing, tau_tl * factor, tau_tl)


def strict_vector(tau_tl: np.ndarray, h: float, v: np.ndarray, v_max: float, dt: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(tau_PL, dissipative part): components opposing their velocity pass (and are the dissipative part);
    the others are scaled by one factor so that sum_i |tau_i| max(v_max, |v_i|) dt <= guard h."""
    tau_tl = np.asarray(tau_tl, dtype=float)
    opposing = tau_tl * v < 0.0
    speed = np.maximum(np.abs(v), v_max)
    need = float(np.sum(np.where(opposing, 0.0, np.abs(tau_tl) * speed))) * dt
    budget = _STRICT_GUARD * h if h > 0.0 else 0.0
    factor = 1.0 if need <= budget else budget / need
    return np.where(opposing, tau_tl, tau_tl * factor), np.where(opposing, tau_tl, 0.0)


class TankSideD:
    """One side's passivity layer in d axes (§3.5, §3.8); attributes as :class:`TankSide`, vectors (d,)."""

    def __init__(self, d: int, *, h0: float, beta: float, saturation: str, v_max: float, tau_max: float,
                 dt: float, tlc: bool, alpha: float = 0.0, h_d: float = 0.0) -> None:
        self.h, self.beta, self.alpha, self.h_d = float(h0), float(beta), float(alpha), float(h_d)
        self.strict = saturation == "strict"
        self.v_max, self.tau_max, self.dt = float(v_max), float(tau_max), float(dt)
        self.tlc = bool(tlc) and alpha > 0.0
        self.tau_prev, self.tlc_prev, self.diss_prev = np.zeros(d), np.zeros(d), np.zeros(d)
        self.x_prev: np.ndarray | None = None
        self.last_seq = -1
        self.delivered = self.sent = self.received = self.tlc_energy = 0.0
        self.violations, self.violation_work = 0, 0.0

    def step(self, x, v, seq: int, energy: float, tau_tl) -> tuple[np.ndarray, float]:
        """Sample k: (tau (d,) [N] held over [k, k+1), energy put in the outgoing packet [J])."""
        x, v, tau_tl = (np.asarray(a, dtype=float) for a in (x, v, tau_tl))
        dq = x - (x if self.x_prev is None else self.x_prev)
        d_hi = float(np.dot(self.tau_prev, dq))
        self.delivered += d_hi
        self.tlc_energy -= float(np.dot(self.tlc_prev, dq))
        h_in = 0.0
        if seq > self.last_seq:
            self.last_seq, h_in = seq, energy
        if self.strict and (np.any(np.abs(dq) > self.v_max * self.dt) or np.any(self.diss_prev * dq > 0.0)):
            self.violations += 1
            over = d_hi - h_in - max(self.h, 0.0)
            if over > 0.0:
                self.violation_work += over
        self.received += h_in
        h = self.h + h_in - d_hi
        out = self.beta * h if h > 0.0 else 0.0
        self.h = h - out
        self.sent += out
        damping = tlc_damping(self.h, self.alpha, self.h_d) if self.tlc else 0.0
        tau_tlc = -damping * v
        if self.strict:
            tau_pl, diss = strict_vector(tau_tl, self.h, v, self.v_max, self.dt)
            diss = diss + tau_tlc
        else:
            tau_pl, diss = predictive_vector(tau_tl, self.h, v, self.dt), np.zeros_like(v)
        raw = tau_pl + tau_tlc
        tau = np.clip(raw, -self.tau_max, self.tau_max)
        scale = np.where(tau == raw, 1.0, tau / np.where(raw == 0.0, 1.0, raw))
        self.tlc_prev, self.diss_prev = tau_tlc * scale, diss * scale
        self.tau_prev, self.x_prev = tau, x.copy()
        return tau, out


def layers_d(arch) -> tuple:
    """(master demand, slave demand) per axis, ``fn(x, v, f, remote) -> tau_TL`` (d,), remote = (x, v, f)."""
    def pd(k, b):
        return lambda x, v, f, r: np.asarray(k) * (r[0] - x) + np.asarray(b) * (r[1] - v)

    if arch.type == "two_layer_pf":
        g = np.asarray(arch.force_gain, dtype=float)
        return (lambda x, v, f, r: -g * r[2]), pd(arch.k_s, arch.b_s)
    return pd(arch.k_m, arch.b_m), pd(arch.k_s, arch.b_s)
