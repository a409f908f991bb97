"""Two-layer approach (Franken et al. 2011; docs/algorithms.md §3): energy bookkeeping, passivity, saturation.

The invariants (§3.7) are checked on full simulations: the bookkeeping identity to round-off, tanks >= 0
under strict saturation, the passivity bound on the energy the actuators deliver, and the Ke = 3000 N/m,
100-sample case where the plain PF diverges. Hypothesis explores random delays, gains, stiffnesses and
initial energies (derandomized, few short runs).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import numba
from numba.core.runtime import _nrt_python as nrt

from teleop_mj import config, jit
from teleop_mj.core import engine
from teleop_mj.core.channel import Line
from teleop_mj.config import registry
from teleop_mj.core.couplings import Packet, Side, min_delay, spec_of
from teleop_mj.core.couplings import two_layer as tl
from teleop_mj.core.couplings.two_layer import (
    predictive_saturation,
    strict_dissipative,
    strict_limit,
    strict_premise_fails,
    strict_saturation,
    tlc_damping,
)
from teleop_mj.core.signatures import ACT
from teleop_mj.errors import ConfigError
from teleop_mj.output.recording import panel_of
from teleop_mj.core.loop import Simulation, simulate
from conftest import CONFIGS, experiment
import reference_two_layer as ref

TL = ("two_layer_pf", "two_layer_pp")


def _identity_residual(r) -> tuple[np.ndarray, float]:
    """H_m + H_s + E_flight + E_delivered - H(0) per sample, and the energy scale it is compared with."""
    s = r.signals
    arch = r.experiment.architecture
    h0 = arch.h_m0 + arch.h_s0
    terms = [s["H_m"], s["H_s"], s["E_flight"], s["E_delivered_m"], s["E_delivered_s"]]
    residual = sum(terms) - h0
    scale = max(h0, max(float(np.max(np.abs(t))) for t in terms), 1.0)
    return residual, scale


def _true_work(s: dict, side: str) -> np.ndarray:
    """Cumulative work of one actuator from the trace: W(k) = sum_{j<k} tau(j) (x(j+1) - x(j)), W(0) = 0."""
    tau, x = s[f"tau_{side}"], s[f"x_{side}"]
    return np.concatenate([[0.0], np.cumsum(tau[:-1] * np.diff(x))])


class KernelSide:
    """One side's compiled passivity layer driven by hand, with ``step`` shaped like the reference
    :class:`reference_two_layer.TankSide` (:func:`~teleop_mj.core.couplings.two_layer.receive`, then
    :func:`~teleop_mj.core.couplings.two_layer.passivity_layer` with the given demand), its state read
    through the kernel's layout (:data:`~teleop_mj.core.couplings.two_layer.STATE`)."""

    def __init__(self, *, h0: float, beta: float, saturation: str, v_max: float, tau_max: float, dt: float,
                 tlc: bool, alpha: float = 0.0, h_d: float = 0.0) -> None:
        cfg = tl.TwoLayerPPConfig(type="two_layer_pp", alpha=alpha, beta=beta, h_d=h_d, saturation=saturation,
                                  v_max=v_max, tau_max=tau_max)
        self.p = tl.side_params(cfg, dt=dt, master=tlc, gain_x=0.0)
        self.p[tl.P_H0] = h0  # may be negative here (a config refuses that)
        self.s = np.zeros(len(tl.STATE))
        tl.reset(None, self.p, self.p, self.s, self.s, None, None)
        self.meas, self.rx = np.zeros(4), np.array(tl.IDLE_PACKET)
        self.tau, self.sig = np.zeros(1), np.zeros(len(tl.SIDE_SIGNALS) + 1)
        # The kernels' one-world (1, n) views of the same memory (world w = 0).
        self._args = tuple(a.reshape(1, -1) for a in (self.p, self.s, self.meas, self.rx, self.tau, self.sig))
        self.k = 0

    def step(self, x: float, v: float, seq: float, energy: float, tau_tl: float) -> tuple[float, float]:
        self.meas[0], self.meas[1] = x, v
        self.rx[0], self.rx[1] = seq, energy
        p, s, meas, rx, tau, sig = self._args
        h_in = tl.receive(0, s, rx)
        tau[0, 0] = tau_tl  # the demand goes in through tau (d axes: one per axis)
        tl.passivity_layer(self.k, 0, p, s, meas, h_in, tau, sig)
        self.k += 1
        return float(self.tau[0]), float(self.s[tl.S_OUT + 1])

    def __getattr__(self, name: str) -> float:
        names = {"h": tl.S_H, "delivered": tl.S_DELIVERED, "sent": tl.S_SENT, "received": tl.S_RECEIVED,
                 "tlc_energy": tl.S_TLC_ENERGY, "violations": tl.S_VIOLATIONS,
                 "violation_work": tl.S_VIOLATION_WORK, "diss_prev": tl.S_DISS_PREV, "last_seq": tl.S_LAST_SEQ}
        if name not in names:
            raise AttributeError(name)
        return float(self.s[names[name]])


# ---------------------------------------------------------------------------------------------- the laws


def test_predictive_saturation_cases():
    dt = 1e-3
    assert predictive_saturation(5.0, 0.0, 1.0, dt) == 0.0  # empty tank: nothing
    assert predictive_saturation(5.0, -1e-3, 1.0, dt) == 0.0
    assert predictive_saturation(5.0, 1e-3, 0.0, dt) == 5.0  # at rest: no predicted work, no division
    assert predictive_saturation(-50.0, 1e-6, 1.0, dt) == -50.0  # dissipative demands always pass
    assert predictive_saturation(2.0, 1.0, 1.0, dt) == 2.0  # affordable
    tau = predictive_saturation(50.0, 0.01, 1.0, dt)  # 50 mJ wanted, 10 mJ available
    assert tau == pytest.approx(10.0) and tau * 1.0 * dt == pytest.approx(0.01)
    assert predictive_saturation(-50.0, 0.01, -1.0, dt) == pytest.approx(-10.0)  # keeps the demand's sign


def test_strict_limit_survives_round_off_at_the_speed_bound():
    """|tau| = strict_limit(h) over a displacement of exactly v_max dt must leave h - tau dq >= 0 in floating
    point too (without the guard factor about 1 in 10 of these cases rounds to a tiny negative tank)."""
    rng = np.random.default_rng(0)
    for h, v_max, dt in zip(10 ** rng.uniform(-8, 2, 5000), rng.uniform(0.1, 10, 5000),
                            rng.choice([1e-3, 5e-4, 2e-3, 1 / 1024], 5000)):
        tau = strict_limit(h, v_max, dt)
        assert h - tau * (v_max * dt) >= 0.0 and h - tau * v_max * dt >= 0.0


def test_strict_limit_and_tlc():
    assert strict_limit(0.0, 2.0, 1e-3) == 0.0 and strict_limit(-1.0, 2.0, 1e-3) == 0.0
    lim = strict_limit(0.01, 2.0, 1e-3)
    assert lim * 2.0 * 1e-3 <= 0.01 and lim == pytest.approx(5.0)
    assert tlc_damping(0.6, 0.1, 0.5) == 0.0
    assert tlc_damping(0.5, 0.1, 0.5) == 0.0
    assert tlc_damping(0.0, 0.1, 0.5) == pytest.approx(0.05)  # d_max = alpha H_d (§3.3 units note)


def test_scalar_laws_match_the_reference_forms_on_random_inputs():
    """Every scalar law of the kernels against the independent reference forms (tests/reference_two_layer.py),
    bit for bit, on seeded random inputs with the boundary values (empty and negative tanks, v = 0, demands
    on both sides of the limits) mixed in."""
    rng = np.random.default_rng(7)
    n = 4000

    def draw(scale):
        x = rng.normal(0.0, scale, n) * 10 ** rng.uniform(-3, 1, n)
        x[rng.random(n) < 0.1] = 0.0
        return x

    tau_tl, h, v, dq, diss = draw(20.0), draw(0.05), draw(0.5), draw(1e-3), draw(5.0)
    v_max, dt = rng.uniform(0.05, 5.0, n), rng.choice([1e-3, 5e-4, 1 / 1024], n)
    alpha, h_d = rng.uniform(0, 20, n), rng.uniform(0, 1, n)
    for i in range(n):
        a = (float(tau_tl[i]), float(h[i]), float(v[i]), float(v_max[i]), float(dt[i]))
        assert predictive_saturation(a[0], a[1], a[2], a[4]) == ref.predictive_saturation(a[0], a[1], a[2], a[4])
        assert strict_limit(a[1], a[3], a[4]) == ref.strict_limit(a[1], a[3], a[4])
        assert (strict_saturation(*a), strict_dissipative(a[0], a[2])) == ref.strict_saturation(*a)
        assert tlc_damping(a[1], float(alpha[i]), float(h_d[i])) == ref.tlc_damping(a[1], float(alpha[i]),
                                                                                     float(h_d[i]))
        assert strict_premise_fails(float(dq[i]), float(diss[i]), a[3] * a[4]) == \
            (not ref.strict_premise_holds(float(dq[i]), float(diss[i]), a[3], a[4]))
    limited = [strict_saturation(*a) != a[0] for a in zip(tau_tl, h, v, v_max, dt)]
    assert 0.2 < np.mean(limited) < 0.95  # both branches were exercised


@pytest.mark.parametrize("saturation", ["predictive", "strict"])
@pytest.mark.parametrize("tlc", [False, True])
def test_passivity_layer_matches_the_reference_tank_on_random_inputs(saturation, tlc):
    """The compiled passivity layer (receive + passivity_layer) against the reference TankSide.step over random
    demands, packets (new, repeated, reordered, idle), displacements and a force limit that binds: the force,
    the packet's energy and every entry of the bookkeeping, bit for bit, in every sample."""
    rng = np.random.default_rng(3 + tlc)
    kw = dict(h0=float(rng.choice([-0.05, 0.0, 0.02])), beta=0.1, saturation=saturation, v_max=0.5, tau_max=25.0,
              dt=1e-3, tlc=tlc, alpha=8.0, h_d=0.3)
    kernel, pure = KernelSide(**kw), ref.TankSide(**kw)
    x, seq = 0.0, -1
    clipped = refused = 0
    for k in range(3000):
        x += float(rng.normal(0.0, 1e-3))
        v = float(rng.normal(0.0, 0.8))
        u = rng.random()
        if u < 0.3:
            seq += int(rng.integers(1, 4))
            packet = (seq, float(rng.exponential(2e-3)))
        elif u < 0.4:
            packet = (seq - int(rng.integers(0, 5)), float(rng.exponential(2e-3)))  # repeated or late
            refused += 1
        else:
            packet = (-1, 0.0)
        tau_tl = float(rng.normal(0.0, 30.0))
        got = kernel.step(x, v, float(packet[0]), packet[1], tau_tl)
        want = pure.step(x, v, packet[0], packet[1], tau_tl)
        assert got == want, k
        clipped += abs(got[0]) == 25.0
        for name in ("h", "delivered", "sent", "received", "tlc_energy", "violations", "violation_work",
                     "diss_prev", "last_seq"):
            assert getattr(kernel, name) == getattr(pure, name), (k, name)
    assert clipped > 10 and refused > 100
    if saturation == "strict":
        assert pure.violations > 100 and pure.violation_work > 0.0


@pytest.mark.parametrize("act", ["act_force", "act_pd"])
def test_demand_kernels_match_the_reference_layers(act):
    """The transparency demand of each act kernel (recorded as tau_tl) against the reference layers, with the
    remote data of the newest accepted packet only (an older packet's data is ignored, as its energy)."""
    rng = np.random.default_rng(11)
    arch = {"type": "two_layer_pf", "force_gain": 0.7} if act == "act_force" else \
        {"type": "two_layer_pp", "k_m": 13.0, "b_m": 3.0}
    exp = experiment(architecture=arch, channel={"delay": 3})
    p_m, _ = spec_of(exp.architecture.type).params(exp)
    demand, _ = ref.layers(exp.architecture)
    s = np.zeros(len(tl.STATE))
    tl.reset(exp, p_m, p_m, s, s, None, None)
    tau, sig = np.zeros(1), np.zeros(len(tl.SIDE_SIGNALS) + 1)
    remote, last = (0.0, 0.0, 0.0), -1
    for k in range(500):
        seq = k - int(rng.integers(0, 4))
        rx = np.array([seq, 0.0, *rng.normal(0.0, 1.0, 3)])
        meas = np.array([*rng.normal(0.0, 1.0, 3), 0.0])
        if seq > last:
            remote, last = tuple(rx[2:]), seq
        getattr(tl, act)(k, 0, p_m[None, :], s.reshape(1, -1), meas[None, :], rx[None, :], tau.reshape(1, -1),
                         sig.reshape(1, -1))
        assert sig[1] == demand(meas[0], meas[1], meas[3], remote), k


def test_packets_are_never_negative_and_the_sent_fraction_is_beta():
    side = KernelSide(h0=1.0, beta=0.25, saturation="predictive", v_max=2.0, tau_max=50.0, dt=1e-3, tlc=False)
    _, out = side.step(0.0, 0.0, -1, 0.0, 0.0)
    assert out == 0.25 and side.h == 0.75
    side = KernelSide(h0=-0.1, beta=0.25, saturation="predictive", v_max=2.0, tau_max=50.0, dt=1e-3, tlc=False)
    _, out = side.step(0.0, 0.0, -1, 0.0, 0.0)
    assert out == 0.0 and side.h == -0.1  # a negative tank sends nothing (it would pull energy, §3.2)


def test_repeated_or_reordered_packets_add_no_energy():
    side = KernelSide(h0=0.0, beta=0.0, saturation="strict", v_max=2.0, tau_max=50.0, dt=1e-3, tlc=False)
    for seq, energy in [(3, 0.1), (3, 0.1), (2, 0.5), (4, 0.2), (4, 0.2), (-1, 0.0)]:
        side.step(0.0, 0.0, seq, energy, 0.0)
    assert side.h == pytest.approx(0.3) and side.received == pytest.approx(0.3)


def test_the_packet_is_emitted_one_sample_after_it_is_built():
    """latency 1: emit at k sends what act built at k-1 (seq k-1, its energy, the measurement), the idle
    packet at k = 0; the spec declares it, and the config's minimum delay is the same number."""
    spec = spec_of("two_layer_pf")
    assert spec.latency == min_delay(spec) == registry.min_delay(spec.name) == 1
    assert spec.packet_ms == spec.packet_sm == tl.PACKET and tl.PACKET.summed == ("energy",)
    exp = experiment(architecture={"type": "two_layer_pf", "beta": 0.5}, channel={"delay": 1})
    p_m, p_s = spec.params(exp)
    s = np.zeros(len(tl.STATE))
    spec.reset(exp, p_m, p_s, s, np.zeros(len(tl.STATE)), None, None)
    tx, tau, sig = np.zeros(5), np.zeros(1), np.zeros(8)
    p_m, s2, tx2 = p_m[None, :], s.reshape(1, -1), tx.reshape(1, -1)  # world 0 of (1, n) arrays
    tl.emit_packet(0, 0, p_m, s2, np.zeros((1, 4)), tx2)
    assert tuple(tx) == tl.IDLE_PACKET == tuple(spec.idle_packets(exp)[0])
    meas = np.array([[0.1, 0.2, 0.3, 0.4]])
    tl.act_force(0, 0, p_m, s2, meas, np.array([tl.IDLE_PACKET]), tau.reshape(1, -1), sig.reshape(1, -1))
    tl.emit_packet(1, 0, p_m, s2, meas, tx2)
    assert tuple(tx) == (0.0, 0.5 * exp.architecture.h_m0, 0.1, 0.2, 0.4)


def _stutter_line(steps: int, delay: int) -> Line:
    """A bad channel of ``delay`` samples: every other sample it delivers again what it delivered the sample
    before (so half the packets arrive twice and the other half never)."""
    due = [[k - delay] if k % 2 == 0 else [k - 1 - delay] for k in range(steps)]
    due = [d if d[0] >= 0 else [] for d in due]
    ptr = np.concatenate([[0], np.cumsum([len(d) for d in due])]).astype(np.int64)
    src = np.array([j for d in due for j in d], dtype=np.int64)
    return Line(engine.CHANNEL_SCHEDULE, delay + 1, ptr, src, np.zeros(steps, dtype=np.uint8), True,
                np.zeros(steps))


@pytest.mark.parametrize("name", TL)
def test_a_duplicating_channel_cannot_duplicate_energy(name):
    """Sequence numbers: with a channel that repeats packets (with their energy: the merge sums the energy of
    every packet it is given), the energy accepted never exceeds the energy sent, and the identity still
    holds (lost packets stay counted as sent and never received)."""
    exp = experiment(architecture={"type": name, "h_m0": 2.0, "h_s0": 2.0, "beta": 0.05},
                     channel={"delay": 7}, sim={"duration": 3.0})
    sim = Simulation(exp)
    sim.ch_ms = _stutter_line(sim.steps, 6)
    sim.ch_sm = _stutter_line(sim.steps, 6)
    r = sim.run()
    s = r.signals
    assert r.stable
    received_s, sent_m = s["E_received_s"][-1], s["E_sent_m"][-1]
    received_m, sent_s = s["E_received_m"][-1], s["E_sent_s"][-1]
    assert 0.0 < received_s <= sent_m and 0.0 < received_m <= sent_s
    assert received_s < 0.75 * sent_m  # about half the packets were lost, none counted twice
    residual, scale = _identity_residual(r)
    assert np.max(np.abs(residual)) < 1e-12 * scale


# ---------------------------------------------------------------------------------------------- invariants


@pytest.mark.parametrize("name", TL)
@pytest.mark.parametrize("delay", [1, 4, 25, 100])
def test_bookkeeping_identity_in_contact(name, delay):
    """§3.7 (1): H_m + H_s + E_flight + E_delivered = H_m(0) + H_s(0) in every sample, to round-off; and the
    tank's Delta H_I is the true work of the held actuator force (ZOH, ideal sensors)."""
    exp = experiment(architecture={"type": name, "h_m0": 3.0, "h_s0": 1.0}, channel={"delay": delay},
                     sim={"duration": 6.0})
    r = simulate(exp)
    s = r.signals
    assert r.stable and r.metrics["contact_samples"] > 0
    residual, scale = _identity_residual(r)
    assert np.max(np.abs(residual)) < 1e-12 * scale
    assert np.min(s["E_flight"]) >= 0.0 and np.max(s["E_flight"]) > 0.0
    for side in ("m", "s"):
        np.testing.assert_allclose(s[f"E_delivered_{side}"], _true_work(s, side), rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("name", TL)
@pytest.mark.parametrize("h0", [0.0, 0.05, 2.0])
def test_strict_saturation_keeps_tanks_nonnegative_and_bounds_delivered_energy(name, h0):
    """§3.7 (2), (3): strict -> H >= -strict_deficit_bound per side, and 0 here: no sample overdrew, so
    H >= 0 exactly in every sample; then the energy the two actuators deliver (from the trace) never exceeds
    the initial energy plus what the TLC took from the operator."""
    exp = experiment(architecture={"type": name, "saturation": "strict", "h_m0": h0, "h_s0": h0},
                     channel={"delay": 10}, sim={"duration": 8.0})
    r = simulate(exp)
    s, m = r.signals, r.metrics
    assert r.stable
    # The premise failed in a few samples (reversals at the turning points), none of which overdrew.
    assert m["strict_violations"] > 0 and m["strict_deficit_bound_m"] == m["strict_deficit_bound_s"] == 0.0
    assert np.min(s["H_m"]) >= 0.0 and np.min(s["H_s"]) >= 0.0
    # The actuators' true work includes the TLC's extraction (negative); without it, what the transparency
    # layer delivered is bounded by the initial energy plus what the TLC took from the operator.
    delivered_by_transparency = _true_work(s, "m") + _true_work(s, "s") + s["E_tlc"]
    assert np.all(delivered_by_transparency <= 2 * h0 + s["E_tlc"] + 1e-12)
    assert np.all(s["E_delivered_m"] + s["E_delivered_s"] <= 2 * h0 + 1e-12)
    # Not vacuous: the TLC extracted energy (also from empty tanks: dissipation always passes, issue 12.5)
    # and the layer spent about all it had.
    assert s["E_tlc"][-1] > 1e-2 and delivered_by_transparency.max() > 2 * h0 * 0.9


def _strict_side(rng, h0: float) -> KernelSide:
    return KernelSide(h0=h0, beta=float(rng.uniform(0, 0.2)), saturation="strict", v_max=1.0, tau_max=50.0,
                    dt=1e-3, tlc=True, alpha=float(rng.uniform(0, 50)), h_d=0.5)


@pytest.mark.parametrize("seed", range(4))
def test_strict_guarantee_both_sides_on_the_kernel(seed):
    """Issue 12.5, the statement of docs/two_layer.md on the compiled passivity layer over random demands, packets and
    displacements: (a) while every sample meets the premise (|dq| <= v_max dt, no reversal against the
    dissipative part), H >= 0 in every sample; (b) otherwise H(k) >= -D(k), D = strict_deficit_bound, and each
    sample adds to D at most its own work max(tau dq, 0)."""
    rng = np.random.default_rng(seed)
    vdt = 1e-3  # v_max dt
    for case in ("premise", "any"):
        side = _strict_side(rng, h0=float(rng.choice([0.0, 1e-3, 0.1])))
        x, v, beyond = 0.0, 0.0, 0
        for k in range(3000):
            d_before = side.violation_work
            seq, energy = (k, float(rng.exponential(1e-4))) if rng.random() < 0.1 else (-1, 0.0)
            tau, _ = side.step(x, v, seq, energy, float(rng.normal(0.0, 20.0)))
            beyond += abs(tau) > strict_limit(side.h, 1.0, 1e-3)  # more than the tank could pay: dissipative
            if k:  # this step accounted the work of the previous force over dq
                assert side.violation_work - d_before <= max(work, 0.0) + 1e-15 * (1.0 + d_before)
            v = float(rng.normal(0.0, 0.6))  # the velocity measured at k+1 (|v| <= v_max mostly)
            if case == "premise":  # a displacement the premise allows: no reversal against the dissipative part
                dq = float(rng.uniform(0.0, 1.0)) * vdt
                dq = -dq if side.diss_prev > 0.0 or (side.diss_prev == 0.0 and rng.random() < 0.5) else dq
                assert not strict_premise_fails(dq, side.diss_prev, 1.0 * 1e-3)
            else:
                dq = float(rng.normal(0.0, 1.5)) * vdt
            work = tau * dq
            x += dq
            if case == "premise":
                assert side.h >= 0.0 and side.violations == 0
            else:
                assert side.h >= -side.violation_work - 1e-15
        if case == "premise":
            assert beyond > 20  # dissipative forces passed beyond what the tank held
        else:
            assert side.violations > 100 and side.violation_work > 0.0 and min(0.0, side.h) >= -side.violation_work - 1e-15


def test_strict_saturation_cases():
    """Dissipative demands pass whatever the tank; any other (v = 0 included) is limited to h / (v_max dt)."""
    assert (strict_saturation(-30.0, 0.0, 1.0, 2.0, 1e-3), strict_dissipative(-30.0, 1.0)) == (-30.0, -30.0)  # empty tank, opposing v: passes
    assert (strict_saturation(30.0, -1.0, -0.1, 2.0, 1e-3), strict_dissipative(30.0, -0.1)) == (30.0, 30.0)
    assert (strict_saturation(30.0, 0.0, 1.0, 2.0, 1e-3), strict_dissipative(30.0, 1.0)) == (0.0, 0.0)  # empty tank, along v: nothing
    assert strict_saturation(30.0, 1e-3, 0.0, 2.0, 1e-3) == strict_limit(1e-3, 2.0, 1e-3)  # at rest: limited
    assert strict_dissipative(30.0, 0.0) == 0.0
    tau, diss = strict_saturation(30.0, 0.01, 0.5, 2.0, 1e-3), strict_dissipative(30.0, 0.5)
    assert tau == pytest.approx(5.0) and tau < 5.0 and diss == 0.0  # h/(v_max dt), shrunk by the guard
    assert strict_saturation(-30.0, 0.01, -0.5, 2.0, 1e-3) == pytest.approx(-5.0)
    assert (strict_saturation(3.0, 0.01, 0.5, 2.0, 1e-3), strict_dissipative(3.0, 0.5)) == (3.0, 0.0)  # affordable
    vdt = 2.0 * 1e-3
    assert not strict_premise_fails(2e-3, 0.0, vdt) and strict_premise_fails(2.1e-3, 0.0, vdt)
    # a dissipative part (-1 N, it opposed v > 0) and the device then moved along it (reversed): premise failed
    assert strict_premise_fails(-1e-4, -1.0, vdt) and not strict_premise_fails(1e-4, -1.0, vdt)


@pytest.mark.parametrize("name", TL)
@pytest.mark.parametrize("v_max", [0.05, 0.5])
def test_strict_step_reference_fails_the_premise_without_overdrawing(name, v_max):
    """Issue 12.5's step reference (h0 = 0.5 J): the step is far faster than v_max, so the premise fails in
    hundreds of samples; the limit h / (max(v_max, |v|) dt) still keeps each sample's predicted work within
    the tank, and here no sample overdrew: both tanks stay >= 0 (the former rule, |tau| <= H/(v_max dt) on
    the total force, took the PP slave tank to -0.044 J at v_max = 0.5, docs/two_layer.md)."""
    r = simulate(experiment(
        architecture={"type": name, "saturation": "strict", "h_m0": 0.5, "h_s0": 0.5, "v_max": v_max},
        channel={"delay": 10}, sim={"duration": 3.0},
        operator={"ki": 0.0, "reference": {"type": "step", "amplitude": 1.0, "start": 0.5}}))
    m = r.metrics
    assert r.stable and m["strict_violations"] > 300
    assert m["strict_deficit_bound_m"] == m["strict_deficit_bound_s"] == 0.0
    assert m["min_tank_m"] >= 0.0 and m["min_tank_s"] >= 0.0
    assert np.max(r.signals["x_s"]) > 0.1  # it moved


def test_strict_overdraw_is_bounded_when_the_premise_fails():
    """The other side of the guarantee, in closed loop: Ke = 3000 N/m, N = 100 with v_max = 2 m/s, below the
    starved master's ~7 m/s. The device reverses inside a sample against a dissipative force in ~1700
    samples; the tanks go below 0, but never below -strict_deficit_bound (which is nearly attained)."""
    r = simulate(_stiff({"type": "two_layer_pf", "saturation": "strict", "h_m0": 5.0, "h_s0": 5.0, "v_max": 2.0}))
    m = r.metrics
    assert r.stable and m["strict_violations"] > 1000
    for side in ("m", "s"):
        bound = m[f"strict_deficit_bound_{side}"]
        assert 0.0 < bound < 0.02
        assert -bound - 1e-15 <= m[f"min_tank_{side}"] < -0.5 * bound  # bounded, and the bound is close
        # Sample by sample: the running overdraw D(k) grows only, and H(k) >= -D(k).
        running = r.signals[f"strict_deficit_{side}"]
        assert running[-1] == bound and np.all(np.diff(running) >= 0.0)
        assert np.all(r.signals[f"H_{side}"] >= -running - 1e-15)
        assert np.any(r.signals[f"H_{side}"] < -0.5 * running)  # and it is nearly attained along the way
    # What the actuators delivered exceeds the initial energy by no more than the TLC's intake + the deficits.
    e_out = _true_work(r.signals, "m") + _true_work(r.signals, "s")
    assert np.max(e_out) <= 10.0 + m["E_tlc"] + m["strict_deficit_bound_m"] + m["strict_deficit_bound_s"] + 1e-9


@pytest.mark.parametrize("name", TL)
def test_strict_empty_tanks_refill_through_the_tlc(name):
    """Seed figs 28/33 (no initial energy, alpha = 20) with strict saturation: the TLC's damping is
    dissipative and always passes, so the operator refills the tanks and the slave reaches the wall (with
    the old rule, which bounded the TLC by the empty tank too, nothing ever moved: E_tlc = 0)."""
    fig = {"two_layer_pf": "fig28_two_layer_pf_contact_sine_no_energy",
           "two_layer_pp": "fig33_two_layer_pp_contact_sine_no_energy"}[name]
    r = simulate(config.load(CONFIGS / f"{fig}.yaml", ["architecture.saturation=strict", "sim.duration=10"]))
    m = r.metrics
    assert r.stable and m["E_tlc"] > 5.0 and m["contact_samples"] > 0 and m["tau_ratio_s"] > 0.2
    assert m["min_tank_m"] >= -m["strict_deficit_bound_m"] and m["min_tank_s"] >= -m["strict_deficit_bound_s"]
    assert m["min_tank_m"] >= 0.0 and m["min_tank_s"] >= 0.0  # and here no sample overdrew at all


@pytest.mark.parametrize("name", TL)
def test_without_initial_energy_the_applied_forces_are_cut(name):
    """Seed figs 28/33: with empty tanks the slave applies a fraction of the transparency demand; with
    enough energy it applies all of it."""
    ratios = {}
    for h0 in (0.0, 20.0):
        exp = experiment(architecture={"type": name, "h_m0": h0, "h_s0": h0}, channel={"delay": 10},
                         sim={"duration": 10.0})
        r = simulate(exp)
        s = r.signals
        ratios[h0] = np.sqrt(np.mean(s["tau_s"] ** 2)) / np.sqrt(np.mean(s["tau_s_tl"] ** 2))
        assert ratios[h0] == pytest.approx(r.metrics["tau_ratio_s"])
    assert ratios[0.0] < 0.5
    assert ratios[20.0] > 0.999


def _stiff(arch: dict) -> config.Experiment:
    """Ke = 3000 N/m, 100 samples each way, lightly damped devices (docs/algorithms.md §0 reference values) and a
    soft operator (PD, no integral) holding a reference 0.2 m behind the wall."""
    return experiment(
        architecture=arch, channel={"delay": 100},
        master={"mass": 0.5, "damping": 0.3}, slave={"mass": 2.0, "damping": 1.2},
        environment={"stiffness": 3000.0, "damping": 10.0},
        operator={"type": "pid", "kp": 50.0, "ki": 0.0, "kd": 2.0,
                  "reference": {"type": "step", "amplitude": 1.0, "start": 0.0}},
        sim={"duration": 10.0},
    )


@pytest.mark.parametrize("saturation", ["predictive", "strict"])
def test_stiff_wall_long_delay_plain_pf_diverges_two_layer_stays_bounded(saturation):
    """§3.7 (4): the plain PF diverges; the two-layer PF touches the wall and stays bounded."""
    plain = simulate(_stiff({"type": "pf"}))
    assert not plain.stable
    assert max(np.max(np.abs(plain.signals["x_m"])), np.max(plain.signals["f_e"])) > 5.0
    # v_max above the fastest sample (the starved master moves at ~7 m/s), so the strict bound is exact.
    arch = {"type": "two_layer_pf", "saturation": saturation, "h_m0": 5.0, "h_s0": 5.0, "v_max": 10.0}
    r = simulate(_stiff(arch))
    s = r.signals
    assert r.stable, r.reason
    low = min(r.metrics["min_tank_m"], r.metrics["min_tank_s"])
    if saturation == "strict":
        assert r.metrics["min_tank_m"] >= -r.metrics["strict_deficit_bound_m"]
        assert r.metrics["min_tank_s"] >= -r.metrics["strict_deficit_bound_s"]
        assert low > -1e-6
    else:
        assert -1e-2 < low < 0.0  # §3.4: the predictive variant overdraws slightly (it predicts dq = v dt)
    assert r.metrics["contact_samples"] > 0
    assert np.max(s["f_e"]) < 150.0 and np.max(np.abs(s["x_s"])) < 0.9 and np.max(np.abs(s["x_m"])) < 1.6
    e_out = _true_work(s, "m") + _true_work(s, "s")
    assert np.max(e_out) <= 10.0 + r.metrics["E_tlc"] + 1e-3  # passivity bound (exact when strict)


# ---------------------------------------------------------------------------------------------- properties


@settings(max_examples=40, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(TL),
    saturation=st.sampled_from(["predictive", "strict"]),
    delay=st.integers(1, 80),
    k_s=st.floats(5.0, 400.0),
    b_s=st.floats(0.0, 120.0),
    stiffness=st.floats(50.0, 5000.0),
    h_m0=st.floats(0.0, 5.0),
    h_s0=st.floats(0.0, 5.0),
    beta=st.floats(0.0, 0.2),
    alpha=st.floats(0.0, 2.0),
)
def test_invariants_hold_for_random_settings(name, saturation, delay, k_s, b_s, stiffness, h_m0, h_s0, beta,
                                             alpha):
    arch = {"type": name, "saturation": saturation, "k_s": k_s, "b_s": b_s, "h_m0": h_m0, "h_s0": h_s0,
            "beta": beta, "alpha": alpha, "v_max": 5.0}
    exp = experiment(architecture=arch, channel={"delay": delay}, environment={"stiffness": stiffness},
                     sim={"duration": 1.5},
                     operator={"type": "pid", "reference": {"type": "sine", "amplitude": 1.0, "frequency": 0.5}})
    r = simulate(exp)
    s = r.signals
    residual, scale = _identity_residual(r)
    assert np.max(np.abs(residual)) < 1e-12 * scale
    assert np.min(s["E_flight"]) >= 0.0
    assert np.all(np.abs(s["tau_m"]) <= exp.architecture.tau_max)
    assert np.all(np.abs(s["tau_s"]) <= exp.architecture.tau_max)
    m = r.metrics
    deficit = m["strict_deficit_bound_m"] + m["strict_deficit_bound_s"]
    event(f"{saturation}, strict premise {'held' if m['strict_violations'] == 0 else 'failed'}, "
          f"{'no ' if deficit == 0 else ''}overdraw")
    if saturation == "strict":
        assert np.min(s["H_m"]) >= -m["strict_deficit_bound_m"] - 1e-15 * scale
        assert np.min(s["H_s"]) >= -m["strict_deficit_bound_s"] - 1e-15 * scale
        assert np.all(_true_work(s, "m") + _true_work(s, "s") + s["E_tlc"] <= h_m0 + h_s0 + s["E_tlc"] + deficit
                      + 1e-12 * scale)


# ---------------------------------------------------------------------------------------------- plumbing


def test_combine_sums_the_energy_of_packets_arriving_together():
    """Issue 13.12: several packets in one sample deliver the sum of their energies with the newest data
    (``energy`` is the packet's summed field); over a jittery FIFO channel with no loss nothing is then lost,
    while keeping only the newest packet (the bug this guards against: no summed field) would lose a large
    part of the energy sent."""
    assert tl.PACKET.summed_mask().tolist() == [0.0, 1.0, 0.0, 0.0, 0.0]
    assert ref.combine([(3, 0.1, 1.0, 2.0, 3.0), (4, 0.25, 4.0, 5.0, 6.0)]) == (4, 0.1 + 0.25, 4.0, 5.0, 6.0)
    exp = experiment(architecture={"type": "two_layer_pp", "h_m0": 2.0, "h_s0": 2.0, "beta": 0.05},
                     channel={"delay": 10, "jitter": {"type": "uniform", "max": 8}}, sim={"duration": 3.0})
    newest = Packet(tl.PACKET.fields)  # no summed field: the newest packet's energy only
    lost = {}
    for variant in ("summed", "newest"):
        sim = Simulation(exp)
        if variant == "newest":
            sim.spec = dataclasses.replace(sim.spec, packet_ms=newest, packet_sm=newest)
        r = sim.run()
        s = r.signals
        assert r.stable
        residual, scale = _identity_residual(r)
        assert np.max(np.abs(residual)) < 1e-12 * scale  # the identity holds either way: loss counts as flight
        # Energy sent but never accepted, beyond what the last 19 samples (max delay) may still carry.
        sent = s["E_sent_m"][-1] + s["E_sent_s"][-1]
        lost[variant] = (s["E_flight"][-1] - 19 * 0.05 * (s["H_m"][-19:].max() + s["H_s"][-19:].max())) / sent
    assert lost["summed"] < 0.0 < 0.2 < lost["newest"]


@numba.njit(ACT)
def _act_constant(k, w, p, s, meas, rx, tau, sig):
    """Another transparency layer: a constant demand p[w, gain_x], over the same passivity layer."""
    h_in = tl.receive(w, s, rx)
    tau[w, 0] = p[w, tl.P_GAIN_X]
    tl.passivity_layer(k, w, p, s, meas, h_in, tau, sig)


def test_transparency_layer_is_swappable_without_touching_the_passivity_layer():
    """A layer that always demands +F (three lines, above) gets bounded by the tank like any other."""
    cfg = tl.TwoLayerPFConfig(type="two_layer_pf", h_m0=0.0, h_s0=0.1, beta=0.0, saturation="strict")
    p = tl.side_params(cfg, dt=1e-3, master=False, gain_x=30.0)
    st_ = np.zeros(len(tl.STATE))
    tl.reset(None, p, p, st_, st_, None, None)
    idle, tau, sig = np.array([tl.IDLE_PACKET]), np.zeros((1, 1)), np.zeros((1, len(tl.SIDE_SIGNALS)))
    p2, s2 = p[None, :], st_.reshape(1, -1)  # world 0 of (1, n) arrays; s2 shares st_'s memory
    x, v = 0.0, 0.0
    for k in range(2000):  # the slave pushed by its own actuator, unit mass, no damping, ZOH exact
        _act_constant(k, 0, p2, s2, np.array([[x, v, 0.0, 0.0]]), idle, tau, sig)
        x, v = x + v * 1e-3 + 0.5 * tau[0, 0] * 1e-6, v + tau[0, 0] * 1e-3
    _act_constant(2000, 0, p2, s2, np.array([[x, v, 0.0, 0.0]]), idle, tau, sig)  # accounts the last held force
    assert st_[tl.S_H] >= 0.0  # exactly; the sum below carries its own round-off
    assert 0.09 < st_[tl.S_DELIVERED] <= 0.1 + 1e-15
    assert 0.5 * v * v == pytest.approx(st_[tl.S_DELIVERED], rel=1e-9)  # the tank paid the kinetic energy


def test_a_swapped_layer_runs_in_the_engine():
    """The same constant layer as the slave's law of a registered spec (one Side replaced): the engine runs
    it, the tank bounds it (strict: H_s >= 0 while the premise holds) and the bookkeeping still closes."""
    exp = experiment(architecture={"type": "two_layer_pf", "saturation": "strict", "k_s": 30.0, "h_s0": 0.1,
                                   "v_max": 5.0}, channel={"delay": 10}, sim={"duration": 2.0})
    sim = Simulation(exp)
    sim.spec = dataclasses.replace(sim.spec, slave=dataclasses.replace(sim.spec.slave, act=_act_constant))
    r = sim.run()
    s, m = r.signals, r.metrics
    assert np.all(s["tau_s_tl"] == 30.0) and np.any(s["tau_s"] < 30.0)
    assert np.min(s["H_s"]) >= -m["strict_deficit_bound_s"]
    residual, scale = _identity_residual(r)
    assert np.max(np.abs(residual)) < 1e-12 * scale


_REPLAYED = ("tau_m", "tau_s", "H_m", "H_s", "tau_m_tl", "tau_s_tl", "E_delivered_m", "E_delivered_s", "E_tlc",
             "E_flight", "E_sent_m", "E_sent_s", "E_received_m", "E_received_s", "strict_violations_m",
             "strict_violations_s", "strict_deficit_m", "strict_deficit_s")


@pytest.mark.parametrize("name", TL)
@pytest.mark.parametrize("saturation", ["predictive", "strict"])
@pytest.mark.parametrize("lossy", [False, True])
def test_kernels_match_the_reference_along_a_run(name, saturation, lossy):
    """Along a simulated run (the compiled laws in the engine), the reference forms replayed on the run's own
    measurements and channel schedule (tests/reference_two_layer.py: TankSide, the layers, the former
    combine/held hooks) give exactly the coupling's forces and every signal it records, every bit."""
    channel = {"delay": 10, "jitter": {"type": "uniform", "max": 8}, "reorder": True, "loss": 0.3} if lossy \
        else {"delay": 10}
    exp = experiment(architecture={"type": name, "saturation": saturation, "h_m0": 0.3, "h_s0": 0.3,
                                   "alpha": 2.0, "v_max": 0.5, "tau_max": 40.0},
                     channel=channel, sim={"duration": 4.0})
    sim = Simulation(exp)
    r = sim.run()
    want = ref.replay(exp, r.signals, sim.ch_ms, sim.ch_sm)
    assert set(_REPLAYED) <= set(want) and set(_REPLAYED) <= set(r.signals)
    for key in _REPLAYED:
        assert r.signals[key].tobytes() == want[key].tobytes(), key  # also the signs of zeros
    m = r.metrics
    assert m["strict_violations"] == want["strict_violations_m"][-1] + want["strict_violations_s"][-1]
    assert (m["strict_deficit_bound_m"], m["strict_deficit_bound_s"]) == (want["strict_deficit_m"][-1],
                                                                         want["strict_deficit_s"][-1])
    assert r.stable and np.any(r.signals["tau_s"] != r.signals["tau_s_tl"])  # the layer did cut
    if saturation == "strict":
        assert m["strict_violations"] > 0


def test_the_replay_also_holds_with_noisy_sensors():
    """The same with the measurements a noisy encoder and force sensor gave the controllers."""
    exp = config.load(CONFIGS / "fig34_two_layer_pp_contact_sine_noisy.yaml",
                      ["sim.duration=3", "architecture.saturation=strict", "architecture.v_max=0.3"])
    sim = Simulation(exp)
    r = sim.run()
    want = ref.replay(exp, r.signals, sim.ch_ms, sim.ch_sm)
    assert "x_m_meas" in r.signals and r.metrics["strict_violations"] > 0
    for key in _REPLAYED:
        assert r.signals[key].tobytes() == want[key].tobytes(), key


def _allocations(fn, n: int = 50) -> int:
    """NRT allocations (arrays, and the views the call makes of its array arguments) of n calls of an ACT law."""
    p, s = tl.side_params(tl.TwoLayerPPConfig(type="two_layer_pp"), dt=1e-3, master=True, gain_x=1.0), \
        np.zeros(len(tl.STATE))
    args = (p[None, :], s[None, :], np.ones((1, 4)), np.array([[0.0, 0.1, 1.0, 1.0, 1.0]]), np.zeros((1, 1)),
            np.zeros((1, 8)))
    fn(0, 0, *args)  # compiled before counting
    before = nrt.memsys_get_stats_alloc()
    for k in range(1, n + 1):
        fn(k, 0, *args)
    return nrt.memsys_get_stats_alloc() - before


@numba.njit(ACT)
def _act_noop(k, w, p, s, meas, rx, tau, sig):
    tau[w, 0] = 0.0


@numba.njit(ACT)
def _act_allocating(k, w, p, s, meas, rx, tau, sig):
    scratch = np.zeros(2)
    tau[w, 0] = scratch[0] + tl.receive(w, s, rx)


def test_the_per_sample_laws_allocate_nothing():
    """The package's act laws are compiled without numba's reference counting (``teleop_mj.jit.njit`` of a
    fixed signature): a call makes no heap object at all, while a plain numba law of the same signature
    counts the views of its arguments; a law that builds an array does not even compile that way."""
    enabled = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    try:
        baseline = _allocations(_act_noop)
        assert baseline > 0  # the counter sees a plain law's argument views
        assert _allocations(_act_allocating) == baseline + 50
        assert _allocations(_act_constant) == baseline  # the test's own layer: views only, no array
        for fn in (tl.act_force, tl.act_pd):
            assert _allocations(fn) == 0, fn
    finally:
        if not enabled:
            nrt.memsys_disable_stats()
    law = jit.njit(ACT)(_act_allocating.py_func)
    with pytest.raises(numba.core.errors.NumbaError):
        law.compile(ACT)


def test_config_needs_a_delay_and_rejects_bad_values():
    base = config.loading._resolve_extends(CONFIGS / "base" / "seed.yaml")
    for bad, key in [({"architecture": {"type": "two_layer_pf"}, "channel": {"delay": 0}}, "channel.delay"),
                     ({"architecture": {"type": "two_layer_pp", "beta": 1.5}}, "architecture.beta"),
                     ({"architecture": {"type": "two_layer_pf", "h_m0": -1.0}}, "architecture.h_m0"),
                     ({"architecture": {"type": "two_layer_pf", "saturation": "soft"}}, "architecture.saturation"),
                     ({"architecture": {"type": "two_layer_pp", "force_gain": 1.0}}, "architecture.force_gain")]:
        data = config.loading._merge(base, {"channel": {"delay": 10}, **bad})
        with pytest.raises(ConfigError) as info:
            config.load_dict(data)
        assert str(info.value).startswith(key), str(info.value)


def test_signals_go_to_the_energy_and_actuator_panels(tmp_path: Path):
    from teleop_mj.cli import main

    spec = spec_of("two_layer_pf")
    names = spec.signal_names + spec.derived_signals
    assert set(names) == set(tl.SIGNALS) and len(names) == len(tl.SIGNALS)
    assert {panel_of(n) for n in names if n.startswith(("H_", "E_"))} == {"energy"}
    assert panel_of("tau_m_tl") == panel_of("tau_s_tl") == "actuator"
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "fig27_two_layer_pf_contact_sine.yaml"), "--set", "sim.duration=0.5",
                 "--out", str(out)]) == 0
    trace = np.load(out / "trace.npz")
    for n in ("H_m", "H_s", "tau_m_tl", "tau_s_tl", "E_flight", "E_delivered_m", "E_delivered_s", "E_tlc") + names:
        assert trace[n].shape == (500,)
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"min_tank_m", "min_tank_s", "E_delivered", "E_tlc", "work_m", "work_s", "strict_violations",
            "strict_deficit_bound_m", "strict_deficit_bound_s"} <= set(metrics)


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("fig*_two_layer_*.yaml")), ids=lambda p: p.stem)
def test_shipped_configs_name_their_seed_figure(path):
    exp = config.load(path)
    fig = int(path.stem[3:5])
    assert 26 <= fig <= 35 and f"Seed figure {fig}" in exp.description
    a = exp.architecture
    # The seed's parameters; its no-energy runs (28, 33) need a faster tank level controller to get anywhere.
    alpha = 20.0 if path.stem.endswith("no_energy") else 0.1
    assert (a.alpha, a.beta, a.h_d, exp.channel.delay) == (alpha, 0.01, 0.5, 10)
    assert (exp.environment.stiffness, exp.environment.damping) == (200.0, 10.0)
