"""Niemeyer–Slotine wave variables (scattering) over a constant delay: ``scattering_pf`` and ``scattering_pp``.

Sources: G. Niemeyer and J.-J. E. Slotine, "Stable adaptive teleoperation", IEEE J. Oceanic Eng. 16(1),
1991 (and "Telemanipulation with time delays", IJRR 23(9), 2004); the equations used here are the
consistent set of ALGORITHMS.md §2.1, not the seed's literal slave formulas (§2.2: read literally they
drive the slave opposite to the master).

Ports and waves (ALGORITHMS.md §2.1), characteristic impedance ``b`` [N s/m], both flows along +x::

    master port (xdot_ml, F_m): F_m is the force the channel exerts against the master;
                                power into the channel  P_m = F_m xdot_ml
    slave port  (xdot_sd, F_s): F_s is the force the slave side exerts on the channel;
                                power out of the channel P_s = F_s xdot_sd

    u = (F + b xdot) / sqrt(2 b)   (master -> slave),   v = (F - b xdot) / sqrt(2 b)   (slave -> master)
    F xdot = (u^2 - v^2) / 2,      u_s(k) = u_m(k - N),  v_m(k) = v_s(k - N)          [u, v in sqrt(W)]

Encoders / decoders (ALGORITHMS.md §2.1 table)::

    PF master (velocity in):  F_m = b xdot_m + sqrt(2b) v_m,   u_m = sqrt(2b) xdot_m + v_m,   tau_m = -F_m
    PP master (force in):     xdot_md = (F_m - sqrt(2b) v_m)/b, u_m = sqrt(2/b) F_m - v_m,     tau_m = -F_m
    slave (force in):         xdot_sd = (sqrt(2b) u_s - F_s)/b, v_s = sqrt(2/b) F_s - u_s,     tau_s = F_s

The local PD controllers on the desired positions (backward Euler, x_d(k) = x_d(k-1) + Ts xdot_d(k))
close an algebraic loop with the decoders; it is solved in closed form (ALGORITHMS.md §2.1)::

    slave:  F_s = B_s (xdot_sd - xdot_s) + K_s (x_sd - x_s),  G_s = B_s + K_s Ts,
            c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s),        F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s)
    PP master: F_m = B_m (xdot_m - xdot_md) + K_m (x_m - x_md), G_m = B_m + K_m Ts,
            c_m = B_m xdot_m + K_m (x_m - x_md(k-1)),         F_m = (b c_m + G_m sqrt(2b) v_m) / (b + G_m)

Mapping to the seed's notation (seed §5, l = master, r = slave): the master formulas are the seed's with
u_l = u_m, v_l = v_m, xdot_l = xdot_m (PF) or xdot_md (PP), F_l = F_m. The seed's slave formulas
``u_r = sqrt(2/b) F_r - v_r``, ``xdot_r = -(F_r - sqrt(2b) v_r)/b`` are ours with the labels swapped: the
seed's v_r is our *received* u_s, its u_r our *sent* v_s, its xdot_r our xdot_sd (physical direction) and
F_r = F_s (ALGORITHMS.md §2.2). Niemeyer–Slotine's v = (b xdot - F)/sqrt(2b) only flips the sign of v.

Channel energy (ALGORITHMS.md §2.3), computed from the port powers, not from the waves::

    E(k) = Ts sum_{j<=k} (F_m xdot_ml - F_s xdot_sd)(j) = (Ts/2) sum_{j=k-N+1}^{k} (u_m(j)^2 + v_s(j)^2) >= 0

(the equality holds without filtering; the test suite checks it to round-off).

Options (``architecture.``; all off by default):

* ``wave_filter_hz``: first-order low-pass on the *received* waves, in the wave domain (ALGORITHMS.md §2.4):
  ``w_f(k) = a w_f(k-1) + (1 - a) w(k)``, ``a = exp(-2 pi f_c Ts)``, at rest initially. |G| <= 1, so the
  filter only removes wave energy and the channel stays passive (E(k) >= energy in flight >= 0).
  ``wave_filter_at`` chooses the received waves it acts on (both, slave: u_s, master: v_m).
* ``impedance_matching``: make the terminations look like ``b`` to the arriving waves (ALGORITHMS.md §2.4):
  ``slave`` sets the slave velocity damping B_s = b (clamped slave: Gamma = (G_s - b)/(G_s + b) = K_s Ts /
  (2 b + K_s Ts) ~ 0); ``both`` also matches the master: B_m = b in PP (same argument with the master held),
  local damping b_m = b in PF (this lowers but does not cancel the reflection of a mass-dominated master).
* ``drift_gain`` lambda_d [1/s]: the energy-limited position-drift correction (ALGORITHMS.md §2.4, fix 2):
  the master also sends x_m; the slave forms ``u_s' = u_s + sqrt(b/2) lambda_d (x_m(k-N) - x_sd(k-1))`` and
  keeps it only within ``[-|u_s|, |u_s|]`` (clipped otherwise), so sum u_s'^2 <= sum u_s^2: still passive.

Signals: ``wave_u_m`` (sent by the master), ``wave_v_m`` (used by the master, after filter), ``wave_u_s``
(used by the slave, after filter and drift correction), ``wave_v_s`` (sent by the slave), ``E_channel``
[J], ``v_sd`` (slave port velocity [m/s]) and, for PP, ``v_md``. Metric: ``min_channel_energy`` [J].
"""
from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import model_validator

from teleop_mj.architectures.base import Coupling, Measurement, Packet, register
from teleop_mj.config import NonNegative, Positive, Strict

__all__ = [
    "ScatteringPFConfig",
    "ScatteringPPConfig",
    "ScatteringPF",
    "ScatteringPP",
    "encode",
    "pf_master",
    "pp_master",
    "slave_port",
    "reflection",
    "filter_coefficient",
    "limit_correction",
]



# --------------------------------------------------------------------------------------------------------
# Pure forms of the wave transforms (the couplings inline the same algebra with plain floats).


def encode(force: float, velocity: float, b: float) -> tuple[float, float]:
    """(u, v) = ((F + b xdot), (F - b xdot)) / sqrt(2b) of one port [sqrt(W)]; F [N], xdot [m/s], b [N s/m]."""
    r = math.sqrt(2.0 * b)
    return (force + b * velocity) / r, (force - b * velocity) / r


def pf_master(velocity: float, v_m: float, b: float) -> tuple[float, float]:
    """PF master decoder: (F_m, u_m) = (b xdot_m + sqrt(2b) v_m, sqrt(2b) xdot_m + v_m)."""
    r = math.sqrt(2.0 * b)
    return b * velocity + r * v_m, r * velocity + v_m


def pp_master(force: float, v_m: float, b: float) -> tuple[float, float]:
    """PP master decoder: (xdot_md, u_m) = ((F_m - sqrt(2b) v_m)/b, sqrt(2/b) F_m - v_m)."""
    return (force - math.sqrt(2.0 * b) * v_m) / b, math.sqrt(2.0 / b) * force - v_m


def slave_port(u_s: float, c_s: float, g_s: float, b: float) -> tuple[float, float, float]:
    """Slave decoder with its PD loop closed: returns (F_s [N], xdot_sd [m/s], v_s [sqrt(W)]).

    F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s), with G_s = B_s + K_s Ts and
    c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s) (ALGORITHMS.md §2.1).
    """
    r = math.sqrt(2.0 * b)
    f = (g_s * r * u_s + b * c_s) / (b + g_s)
    return f, (r * u_s - f) / b, math.sqrt(2.0 / b) * f - u_s


def reflection(z: float, b: float) -> float:
    """Reflection coefficient Gamma = (Z - b)/(Z + b) of a termination F = Z xdot (ALGORITHMS.md §2.4)."""
    return (z - b) / (z + b)


def filter_coefficient(cutoff_hz: float | None, dt: float) -> float:
    """Pole a = exp(-2 pi f_c Ts) of the first-order wave filter (0: no filter, w_f = w exactly).

    The same pole as :func:`teleop_mj.estimation.lowpass_coefficient`, written out here because importing
    the estimation module (scipy, filterpy) would add ~1 s to every start-up."""
    return 0.0 if cutoff_hz is None else math.exp(-2.0 * math.pi * cutoff_hz * dt)


def limit_correction(u: float, delta: float) -> float:
    """u + delta clipped to [-|u|, |u|]: a correction that never adds wave energy (ALGORITHMS.md §2.4)."""
    w = u + delta
    m = abs(u)
    return m if w > m else (-m if w < -m else w)


# --------------------------------------------------------------------------------------------------------
# Configuration


class _WaveConfig(Strict):
    """Common keys of ``scattering_pf`` / ``scattering_pp`` (``architecture.``).

    Attributes:
        b: characteristic wave impedance [N s/m] (ALGORITHMS.md §0: 25).
        b_s, k_s: slave PD on the desired position, i.e. velocity PI [N s/m], [N/m].
        wave_filter_hz: cutoff [Hz] of the first-order low-pass on received waves; absent: no filter.
        wave_filter_at: which received waves it filters: ``both``, ``slave`` (u_s) or ``master`` (v_m).
        impedance_matching: ``none``, ``slave`` (B_s = b) or ``both`` (also the master; see the module doc).
        drift_gain: lambda_d [1/s] of the energy-limited drift correction; 0: off.
        naive_hold: over a lossy channel, re-use the last wave when none arrived (duplicates wave energy:
            not passive; for demonstration only). Default: a missing wave is a zero wave.
    """

    min_delay: ClassVar[int] = 1  # the wave loop is algebraic with N = 0 (ALGORITHMS.md §0)

    b: Positive = 25.0
    b_s: NonNegative = 64.0
    k_s: NonNegative = 40.0
    wave_filter_hz: Positive | None = None
    wave_filter_at: Literal["both", "slave", "master"] = "both"
    impedance_matching: Literal["none", "slave", "both"] = "none"
    drift_gain: NonNegative = 0.0
    naive_hold: bool = False

    @model_validator(mode="after")
    def _matching_owns_its_gains(self):
        # With matching on, the matched dampings are b by definition: an explicit value would be ignored.
        owned = {"none": (), "slave": ("b_s",), "both": ("b_s", "b_m")}[self.impedance_matching]
        for key in owned:
            if key in self.model_fields_set:
                raise ValueError(f"{key}: set to b by impedance_matching: {self.impedance_matching}; remove it")
        if self.wave_filter_at != "both" and self.wave_filter_hz is None:
            raise ValueError("wave_filter_at: needs wave_filter_hz")
        return self

    def slave_damping(self) -> float:
        return self.b if self.impedance_matching != "none" else self.b_s

    def master_damping(self) -> float:
        return self.b if self.impedance_matching == "both" else self.b_m  # type: ignore[attr-defined]


class ScatteringPFConfig(_WaveConfig):
    """``architecture.type: scattering_pf``: master velocity in, reflected force out.

    b_m: local damping at the master [N s/m] outside the channel (tau_m = -F_m - b_m xdot_m); 0 by default.
    """

    type: Literal["scattering_pf"]
    b_m: NonNegative = 0.0


class ScatteringPPConfig(_WaveConfig):
    """``architecture.type: scattering_pp``: force in at both ends, velocity PI at both ends.

    b_m, k_m: master PD on its desired position x_md [N s/m], [N/m] (ALGORITHMS.md §0: 16, 10).
    """

    type: Literal["scattering_pp"]
    b_m: NonNegative = 16.0
    k_m: NonNegative = 10.0


# --------------------------------------------------------------------------------------------------------
# Couplings


class _Wave(Coupling):
    """Shared slave side, channel energy and signals. Packets: master (u_m, x_m), slave (v_s,).

    The per-sample laws are closures over plain floats built in ``__init__`` (the loop's hottest code, as in
    :class:`~teleop_mj.architectures.four_channel.FourChannel`): no attribute lookup or method binding per
    sample. All the mutable per-sample state is in the ``nonlocal`` variables of :meth:`_install`: the
    filtered waves ``uf``, ``vf``, the desired positions ``x_sd`` (and ``x_md``, PP), the master port power
    ``p_m`` of the sample, the channel energy, the packets to emit and the signal buffers (bound by
    ``allocate``). ``reset`` and ``allocate`` reach that state through the closures ``_reset_state`` and
    ``_bind_signals``.
    """

    latency: ClassVar[int] = 1  # the sent wave depends on the wave received in the same sample
    chunked_signals: ClassVar[bool] = True  # the closures write sample k at k & mask
    signal_names: ClassVar[tuple[str, ...]] = (
        "wave_u_m", "wave_v_m", "wave_u_s", "wave_v_s", "E_channel", "v_sd",
    )
    _pp: ClassVar[bool] = False  # which master law _install builds

    def held(self, packet: Packet) -> Packet:
        """A sample with no new packet gets a zero wave (the position, which carries no energy, is kept).

        Re-using the last wave would deliver its energy twice. With every wave delivered at most once
        (the channel drops stale and superseded packets) the sampled channel stays passive under loss,
        jitter and reordering: sum_j<=k u_s(j)^2 <= sum_j<=k u_m(j)^2, and likewise for v, so
        E(k) >= 0 (docs/channel.md). ``naive_hold`` re-uses the wave instead, to show the failure.
        """
        if self.cfg.naive_hold:
            return packet
        return (0.0,) + tuple(packet[1:])

    def __init__(self, cfg: _WaveConfig, *, dt: float) -> None:
        super().__init__(dt=dt)
        self.cfg = cfg
        self._install(cfg, self.dt)

    def _install(self, cfg: _WaveConfig, dt: float) -> None:
        """Build the per-sample closures (both sides) and their state; see the class docstring."""
        b = cfg.b
        r = math.sqrt(2.0 * b)  # sqrt(2b)
        ir = math.sqrt(2.0 / b)  # sqrt(2/b)
        bs, ks = cfg.slave_damping(), cfg.k_s
        gs = bs + ks * dt  # G_s = B_s + K_s Ts
        gs_r, b_gs, nbs = gs * r, b + gs, -bs  # (gs r) u_s is gs * r * u_s, evaluated left to right
        a = filter_coefficient(cfg.wave_filter_hz, dt)
        a_s = a if cfg.wave_filter_at in ("both", "slave") else 0.0  # a = 0: the filter passes w exactly
        a_m = a if cfg.wave_filter_at in ("both", "master") else 0.0
        ca_s, ca_m = 1.0 - a_s, 1.0 - a_m
        drift = math.sqrt(b / 2.0) * cfg.drift_gain
        bm = cfg.master_damping()
        km = cfg.k_m if self._pp else 0.0  # type: ignore[attr-defined]
        gm = bm + km * dt  # PP: G_m = B_m + K_m Ts
        gm_r, b_gm = gm * r, b + gm

        # Per-sample state (reset sets it from the first measurements).
        uf = vf = 0.0  # filter states of the received waves (u_s, v_m)
        x_sd = x_md = 0.0  # desired positions [m]: slave, and the PP master
        p_m = 0.0  # master port power of this sample [W], summed into E with the slave's
        energy = 0.0  # channel energy E [J]
        tx_m: Packet = (0.0, 0.0)  # packets built in act_* at k, emitted at k+1 (latency 1)
        tx_s: Packet = (0.0,)
        s_um = s_vm = s_us = s_vs = s_e = s_vsd = s_vmd = []  # signal buffers (allocate)
        mask = -1  # sample k is written at k & mask (Coupling.allocate)

        def reset_state(meas_m: Measurement, meas_s: Measurement) -> None:
            nonlocal uf, vf, x_sd, x_md, p_m, energy, tx_m, tx_s
            # The desired positions start at the devices (no initial drift).
            x_sd = meas_s[0]
            x_md = meas_m[0]
            p_m = energy = uf = vf = 0.0
            tx_m = (0.0, meas_m[0])
            tx_s = (0.0,)

        def bind_signals(sig: dict[str, list[float]], index_mask: int) -> None:
            nonlocal s_um, s_vm, s_us, s_vs, s_e, s_vsd, s_vmd, mask
            mask = index_mask
            s_um, s_vm = sig["wave_u_m"], sig["wave_v_m"]
            s_us, s_vs = sig["wave_u_s"], sig["wave_v_s"]
            s_e, s_vsd = sig["E_channel"], sig["v_sd"]
            s_vmd = sig.get("v_md", [])

        def emit_master(k: int, meas: Measurement) -> Packet:
            return tx_m

        def emit_slave(k: int, meas: Measurement) -> Packet:
            return tx_s

        def act_slave(k: int, meas: Measurement, rx: Packet) -> float:
            nonlocal uf, x_sd, tx_s, energy
            x, v, _, _ = meas
            u_in, x_m_remote = rx
            u = a_s * uf + ca_s * u_in  # a = 0: u = u_in exactly
            uf = u
            xs = x_sd
            if drift:
                # x_m(k - N); before the first packet u = 0, so the clip keeps the correction at 0.
                w = u + drift * (x_m_remote - xs)
                m = abs(u)
                u = m if w > m else (-m if w < -m else w)
            c = nbs * v + ks * (xs - x)  # c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s)
            f = (gs_r * u + b * c) / b_gs  # F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s)
            xd = (r * u - f) / b  # xdot_sd
            x_sd = xs + dt * xd
            v_out = ir * f - u  # v_s = sqrt(2/b) F_s - u_s
            tx_s = (v_out,)
            energy += dt * (p_m - f * xd)
            i = k & mask
            s_us[i] = u
            s_vs[i] = v_out
            s_e[i] = energy
            s_vsd[i] = xd
            return f

        def act_master_pf(k: int, meas: Measurement, rx: Packet) -> float:
            nonlocal vf, tx_m, p_m
            x, v, _, _ = meas
            w = a_m * vf + ca_m * rx[0]
            vf = w
            f = b * v + r * w  # F_m = b xdot_m + sqrt(2b) v_m
            u = r * v + w  # u_m = sqrt(2b) xdot_m + v_m
            tx_m = (u, x)
            p_m = f * v
            i = k & mask
            s_um[i] = u
            s_vm[i] = w
            return -f - bm * v

        def act_master_pp(k: int, meas: Measurement, rx: Packet) -> float:
            nonlocal vf, tx_m, p_m, x_md
            x, v, _, _ = meas
            w = a_m * vf + ca_m * rx[0]
            vf = w
            xm = x_md
            c = bm * v + km * (x - xm)  # c_m = B_m xdot_m + K_m (x_m - x_md(k-1))
            f = (b * c + gm_r * w) / b_gm  # F_m = (b c_m + G_m sqrt(2b) v_m) / (b + G_m)
            xd = (f - r * w) / b  # xdot_md
            x_md = xm + dt * xd
            u = ir * f - w  # u_m = sqrt(2/b) F_m - v_m
            tx_m = (u, x)
            p_m = f * xd
            i = k & mask
            s_um[i] = u
            s_vm[i] = w
            s_vmd[i] = xd
            return -f

        self._reset_state = reset_state
        self._bind_signals = bind_signals
        self.emit_master = emit_master  # type: ignore[method-assign]
        self.emit_slave = emit_slave  # type: ignore[method-assign]
        self.act_master = act_master_pp if self._pp else act_master_pf  # type: ignore[method-assign]
        self.act_slave = act_slave  # type: ignore[method-assign]

    @property
    def idle_master(self) -> Packet:
        return (0.0, 0.0)

    @property
    def idle_slave(self) -> Packet:
        return (0.0,)

    def reset(self, meas_m: Measurement, meas_s: Measurement) -> None:
        self._reset_state(meas_m, meas_s)

    def allocate(self, steps: int, *, chunk: int = 0) -> None:
        super().allocate(steps, chunk=chunk)
        self._bind_signals(self._signals, self._index_mask)

    def metrics(self, signals: dict[str, np.ndarray]) -> dict[str, float]:
        e = signals["E_channel"]
        return {"min_channel_energy": float(np.min(e)) if len(e) else float("nan")}

    def act_master(self, k: int, meas: Measurement, rx: Packet) -> float:  # replaced per instance
        raise NotImplementedError

    def act_slave(self, k: int, meas: Measurement, rx: Packet) -> float:  # replaced per instance
        raise NotImplementedError


class ScatteringPF(_Wave):
    """Wave-variable position-force: the master's velocity drives the channel, the force comes back.

    Master law (``act_master``): F_m = b xdot_m + sqrt(2b) v_m, u_m = sqrt(2b) xdot_m + v_m,
    tau_m = -F_m - b_m xdot_m.
    """


class ScatteringPP(_Wave):
    """Wave-variable position-position: force in at both ends, velocity PI on both devices.

    Master law (``act_master``): the PD on x_md closed with the decoder, F_m = (b c_m + G_m sqrt(2b) v_m) /
    (b + G_m), xdot_md = (F_m - sqrt(2b) v_m)/b, u_m = sqrt(2/b) F_m - v_m, tau_m = -F_m.
    """

    signal_names: ClassVar[tuple[str, ...]] = _Wave.signal_names + ("v_md",)
    _pp: ClassVar[bool] = True


_EXAMPLE = {"channel": {"delay": 10}}


@register("scattering_pf", config=ScatteringPFConfig, example=_EXAMPLE,
          summary="Niemeyer-Slotine wave variables, position-force")
def _scattering_pf(experiment) -> ScatteringPF:
    return ScatteringPF(experiment.architecture, dt=experiment.sim.dt)


@register("scattering_pp", config=ScatteringPPConfig, example=_EXAMPLE,
          summary="Niemeyer-Slotine wave variables, position-position")
def _scattering_pp(experiment) -> ScatteringPP:
    return ScatteringPP(experiment.architecture, dt=experiment.sim.dt)
