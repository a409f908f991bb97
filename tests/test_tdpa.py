"""Time-domain passivity (tdpa_pf, tdpa_pp): observer bookkeeping, the controller law, the two-port inequality
E_out,side(k) <= E_in,other(k-N) (exact for the strict variant, within the prediction-error bound for the
predictive one), and a stiff wall that the plain coupling cannot hold and TDPA can.

Every check recomputes from the trace, with its own numpy code, what the coupling computed in its loop; the
compiled kernels (teleop_mj/core/couplings/tdpa.py) are compared, bit for bit, with the independent reference
forms of tests/reference_tdpa.py on seeded random inputs and along simulated runs.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from teleop_mj import config
from teleop_mj.core.couplings import min_delay, spec_of
from teleop_mj.core.couplings import tdpa as kernels
from teleop_mj.core.couplings.tdpa import STRICT_GUARD, pc_force, port_energies, prediction_excess
from teleop_mj.core.loop import simulate
from conftest import CONFIGS, experiment
from reference_tdpa import pc_force as reference_pc_force
from reference_tdpa import reference_sides

DT = 1e-3
ROUND = 1e-12  # J: floating-point slack of the running energy sums (they stay below ~100 J here)


def tdpa(kind: str, *, delay: int, pc: str = "strict", ke: float = 3000.0, duration: float = 4.0, **arch):
    """Seed contact scenario (the sine reaches the wall at t ~ 1.5 s) under tdpa_<kind>."""
    if kind == "pf":
        arch.setdefault("b_m", 10.0)  # PF needs master damping to give the slave a budget (core/couplings/tdpa.py)
    return simulate(experiment(architecture={"type": f"tdpa_{kind}", "pc": pc, **arch}, channel={"delay": delay},
                               environment={"stiffness": ke}, sim={"duration": duration}))


def delayed(a: np.ndarray, n: int) -> np.ndarray:
    """a(k - n), 0 before the first value arrives (the idle packet carries no energy)."""
    return np.concatenate([np.zeros(min(n, len(a))), a[: max(len(a) - n, 0)]])


def port_gaps(result, n: int) -> tuple[np.ndarray, np.ndarray]:
    """E_out,m(k) - E_in,s(k-N) and E_out,s(k) - E_in,m(k-N) [J], from the trace's forces and positions."""
    s = result.signals
    in_m, out_m = port_energies(s["tau_m"], s["x_m"])
    in_s, out_s = port_energies(s["tau_s"], s["x_s"])
    return out_m - delayed(in_s, n), out_s - delayed(in_m, n)


# --------------------------------------------------------------------------------------------------------
# The controller law


@settings(max_examples=200, derandomize=True, deadline=None)
@given(tau=st.floats(-500, 500), budget=st.floats(-1, 1), v=st.floats(-5, 5), eps=st.sampled_from([0.0, 2e-4]))
def test_pc_force_is_the_projection_onto_the_budget(tau, budget, v, eps):
    out = pc_force(tau, budget, v, DT, eps)
    assert out == reference_pc_force(tau, budget, v, DT, eps)  # the compiled helper is the closed form
    b = max(budget, 0.0)
    assert out * v * DT + abs(out) * eps <= b * (1 + 1e-12) + 1e-18  # worst-case work fits the budget
    assert out == 0.0 or np.sign(out) == np.sign(tau)  # never reverses the demand
    assert abs(out) <= abs(tau)
    if tau * v * DT + abs(tau) * eps <= b:
        assert out == tau  # a demand that fits passes untouched


def test_dissipative_demand_passes_an_empty_budget_only_when_certainly_dissipative():
    # Opposing a velocity of 0.5 m/s: predicted dissipative; strict needs |v| dt > eps = 2e-4 m.
    assert pc_force(-30.0, 0.0, 0.5, DT, 0.0) == -30.0
    assert pc_force(-30.0, 0.0, 0.5, DT, 2e-4) == -30.0
    assert pc_force(-30.0, 0.0, 0.1, DT, 2e-4) == 0.0  # 1e-4 m < eps: Δx could be +-, nothing is certain
    assert pc_force(30.0, 0.0, 0.5, DT, 0.0) == 0.0  # energy out with no budget


# --------------------------------------------------------------------------------------------------------
# The declaration and the compiled kernels, against the reference forms (tests/reference_tdpa.py)


@pytest.mark.parametrize("name", ["tdpa_pf", "tdpa_pp"])
def test_spec_declares_the_packet_the_signals_and_no_latency(name):
    spec = spec_of(name)
    for packet in (spec.packet_ms, spec.packet_sm):
        # E_in is cumulative: never summed when packets merge, re-delivered unchanged on hold.
        assert packet.fields == ("x", "v", "a", "f", "E_in") and packet.summed == ()
    assert spec.latency == min_delay(spec) == 0 and spec.loss_policy == "hold"
    assert spec.master.state == spec.slave.state == ("E_in", "E_out", "tau_prev", "x_prev")
    assert set(spec.signal_names) == set(kernels.SIGNALS) and len(spec.signal_names) == len(kernels.SIGNALS)
    assert all(n.endswith("_m") or n == "tau_m_tl" for n in spec.master.signals)
    idle_ms, idle_sm = spec.idle_packets(experiment(architecture={"type": name}))
    assert not idle_ms.any() and not idle_sm.any()  # before anything arrives: no data, no energy


def arch_of(kind: str, pc: str) -> dict:
    return {"type": f"tdpa_{kind}", "pc": pc, **({"b_m": 10.0, "force_gain": 0.8} if kind == "pf" else {})}


@pytest.mark.parametrize("kind", ["pf", "pp"])
@pytest.mark.parametrize("pc", ["predictive", "strict"])
def test_kernels_match_the_reference_on_seeded_random_inputs(kind, pc):
    """emit/act of both sides, called as the engine calls them, on random measurements and packets: packet,
    force, signals and state equal the reference side's, bit for bit, in clipped and unclipped samples."""
    rng = np.random.default_rng(1414)
    e = experiment(architecture=arch_of(kind, pc), sim={"duration": 1.0})
    p_m, p_s = kernels.params(e)
    s_m, s_s = np.zeros(4), np.zeros(4)
    x0 = rng.normal(0.0, 0.1, 2)
    kernels.reset(e, p_m, p_s, s_m, s_s, np.array([x0[0], 0.1, 0.0, 0.0]), np.array([x0[1], 0.0, 0.0, 1.0]))
    refs = reference_sides(e, x0[0], x0[1])
    # The engine's calling convention with one world (w = 0): (1, n) views, so the kernels mutate s_m, s_s.
    sides = ((kernels.emit_master, kernels.act_master, p_m[None, :], s_m.reshape(1, -1)),
             (kernels.emit_slave, kernels.act_slave, p_s[None, :], s_s.reshape(1, -1)))
    n = 2000
    x = x0 + np.cumsum(rng.normal(0.0, 1e-3, (n, 2)), axis=0)
    meas = np.stack([x, rng.normal(0.0, 0.5, (n, 2)), rng.normal(0.0, 5.0, (n, 2)), rng.normal(0.0, 10.0, (n, 2))],
                    axis=-1)
    meas[::37, :, 1] = 0.0  # velocity exactly 0: only the budget decides
    remote = rng.normal(0.0, 0.3, (n, 2, 4))
    e_in_rx = np.cumsum(rng.exponential(3e-3, (n, 2)), axis=0)  # cumulative, as received
    e_in_rx[n // 2:] *= 0.2  # budgets also run out (W < 0)
    tx, tau, sig = np.empty((1, 5)), np.empty((1, 1)), np.empty((1, 4))
    clipped = passed = 0
    for k in range(n):
        for j, ((emit, act, p, s), ref) in enumerate(zip(sides, refs)):
            m = meas[k, j].copy()
            emit(k, 0, p, s, m[None, :], tx)
            assert tuple(tx[0]) == ref.emit(tuple(m))
            rx = np.append(remote[k, j], e_in_rx[k, j])
            act(k, 0, p, s, m[None, :], rx[None, :], tau, sig)
            assert tau[0, 0] == ref.act(tuple(m), tuple(rx))
            assert tuple(sig[0]) == ref.signals[-1]
            assert tuple(s[0]) == (ref.e_in, ref.e_out, ref.tau_prev, ref.x_prev)
            clipped += tau[0, 0] != sig[0, 3]
            passed += tau[0, 0] == sig[0, 3]
    assert clipped > 200 and passed > 200  # both branches of the PC were exercised


def replay(result, *, age: bool) -> dict[str, np.ndarray]:
    """The run re-done by the reference sides from what each side measured (the recorded *_meas / *_est
    signals) and received: the other side's packet of sample k - N (constant delay), or of k - age(k) over a
    network line (the packet in use; nothing summed, so hold re-delivers it unchanged), idle (zeros) before."""
    s, e = result.signals, result.experiment
    n = len(s["t"])
    meas = {c: np.stack([s[f"x_{c}_meas"], s[f"v_{c}_est"], s[f"a_{c}_est"], s[f"f_{f}_meas"]], axis=1)
            for c, f in (("m", "h"), ("s", "e"))}
    ref_m, ref_s = reference_sides(e, float(s["x_m"][0]), float(s["x_s"][0]))
    d_ms, d_sm = e.channel.delays
    src_ms = np.arange(n) - (s["channel_ms_age"] if age else d_ms)
    src_sm = np.arange(n) - (s["channel_sm_age"] if age else d_sm)
    sent = {"m": [], "s": []}
    tau = {"m": [], "s": []}
    idle = (0.0,) * 5
    for k in range(n):
        sent["m"].append(ref_m.emit(tuple(meas["m"][k])))
        sent["s"].append(ref_s.emit(tuple(meas["s"][k])))
        rx_s = sent["m"][int(src_ms[k])] if 0 <= src_ms[k] <= k else idle
        rx_m = sent["s"][int(src_sm[k])] if 0 <= src_sm[k] <= k else idle
        tau["m"].append(ref_m.act(tuple(meas["m"][k]), rx_m))
        tau["s"].append(ref_s.act(tuple(meas["s"][k]), rx_s))
    out = {"tau_m": np.array(tau["m"]), "tau_s": np.array(tau["s"])}
    for c, ref in (("m", ref_m), ("s", ref_s)):
        table = np.array(ref.signals)
        for j, name in enumerate(("E_in", "E_out", "E_obs")):
            out[f"{name}_{c}"] = table[:, j]
        out[f"tau_{c}_tl"] = table[:, 3]
    return out


NOISY = {"master": {"position_noise": 2e-5, "force_noise": 0.05},
         "slave": {"position_resolution": 1e-5, "estimator": {"type": "kf"}}}


@pytest.mark.parametrize(("kind", "pc", "channel"), [
    ("pp", "predictive", {"delay": 7}),
    ("pf", "strict", {"delay": 4, "delay_back": 9}),
    ("pf", "predictive", {"delay": 10, "loss": 0.3, "jitter": {"type": "uniform", "max": 8}, "reorder": True}),
    ("pp", "strict", {"delay": 10, "burst": {"p_enter": 0.05, "p_exit": 0.2}, "jitter": {"type": "uniform", "max": 4}}),
], ids=["pp_delay7", "pf_strict_asymmetric", "pf_lossy_reordering", "pp_strict_bursty"])
def test_loop_matches_the_reference_replay(kind, pc, channel):
    """Along a simulated run (noisy sensors, so every measurement is in the trace): the engine's forces and
    signals equal the reference sides fed with the same measurements and packets, bit for bit."""
    r = simulate(experiment(architecture=arch_of(kind, pc), channel=channel, sensors=NOISY,
                            environment={"stiffness": 3000.0}, sim={"duration": 2.5, "seed": 3}))
    lossy = not r.experiment.channel.ideal
    expected = replay(r, age=lossy)
    for name, values in expected.items():
        np.testing.assert_array_equal(r.signals[name], values, err_msg=name)
    s = r.signals
    assert r.metrics["contact_samples"] > 50 and np.any(s["tau_s"] != s["tau_s_tl"])  # the PC acted
    if lossy:  # not vacuous: packets were held and merged
        assert np.count_nonzero(np.diff(s["channel_sm_age"]) > 0) > 100


def _compiled_fresh(fn, sig):
    """``fn`` compiled anew without the disk cache, so its LLVM IR can be inspected."""
    import numba

    return numba.njit(sig, cache=False)(fn.py_func if hasattr(fn, "py_func") else fn)


def test_per_sample_kernels_allocate_nothing():
    """No kernel, nor a helper it calls, asks numba's runtime for memory (no arrays, lists or tuples built
    per call); a function that does is seen (the check can fail)."""
    from numba import types

    from teleop_mj.core.couplings import four_channel
    from teleop_mj.core.signatures import ACT, EMIT, F2

    f, i = types.float64, types.int64
    laws = [(kernels.emit_master, EMIT), (kernels.emit_slave, EMIT), (kernels.act_master, ACT), (kernels.act_slave, ACT),
            (four_channel.act_master, ACT), (four_channel.act_slave, ACT), (kernels.observe, types.void(i, F2, F2)),
            (kernels.control, types.void(i, F2, F2, F2, F2, F2, F2)), (kernels.pc_force, f(f, f, f, f, f)),
            (kernels.pc_vector, types.void(i, F2, F2, f, f, f))]

    def allocates(fn, sig) -> bool:
        ir = "".join(_compiled_fresh(fn, sig).inspect_llvm().values())
        return any(name in ir for name in ("NRT_MemInfo_alloc", "NRT_Allocate", "NRT_MemInfo_new"))

    def grows(k, w, p, s, meas, tx):
        tmp = np.zeros(tx.shape[1])
        tx[w, 0] = tmp.sum()

    assert allocates(grows, EMIT)
    assert [fn.__name__ for fn, sig in laws if allocates(fn, sig)] == []


# --------------------------------------------------------------------------------------------------------
# Observer and controller inside the loop, against a numpy re-computation from the trace


@pytest.mark.parametrize("kind", ["pf", "pp"])
@pytest.mark.parametrize("pc", ["predictive", "strict"])
def test_loop_matches_reference_observer_and_controller(kind, pc):
    n = 10
    r = tdpa(kind, delay=n, pc=pc)
    s, arch = r.signals, r.experiment.architecture
    eps = arch.a_max * DT * DT if pc == "strict" else 0.0
    for side, other in (("m", "s"), ("s", "m")):
        e_in, e_out = port_energies(s[f"tau_{side}"], s[f"x_{side}"])
        np.testing.assert_allclose(s[f"E_in_{side}"], e_in, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s[f"E_out_{side}"], e_out, rtol=0, atol=1e-12)
        obs = delayed(port_energies(s[f"tau_{other}"], s[f"x_{other}"])[0], n) - e_out
        np.testing.assert_allclose(s[f"E_obs_{side}"], obs, rtol=0, atol=1e-12)
        guard = STRICT_GUARD if pc == "strict" else 1.0
        expected = [reference_pc_force(t, w * guard, v, DT, eps)
                    for t, w, v in zip(s[f"tau_{side}_tl"], s[f"E_obs_{side}"], s[f"v_{side}"])]
        np.testing.assert_array_equal(s[f"tau_{side}"], expected)
    assert r.metrics["contact_samples"] > 50
    # The controller did act (else this test proves nothing about it).
    assert np.any(s["tau_s"] != s["tau_s_tl"])


def test_observer_uses_the_measured_position():
    r = simulate(experiment(architecture={"type": "tdpa_pp"}, channel={"delay": 5}, sim={"duration": 3.0, "seed": 2},
                            sensors={"master": {"position_noise": 2e-5}, "slave": {"position_resolution": 1e-5}}))
    s = r.signals
    for side in "ms":
        e_in, e_out = port_energies(s[f"tau_{side}"], s[f"x_{side}_meas"])
        np.testing.assert_allclose(s[f"E_out_{side}"], e_out, rtol=0, atol=1e-12)
        assert not np.allclose(s[f"E_out_{side}"], port_energies(s[f"tau_{side}"], s[f"x_{side}"])[1], atol=1e-9)


# --------------------------------------------------------------------------------------------------------
# The two-port inequality


@pytest.mark.parametrize("kind", ["pf", "pp"])
@pytest.mark.parametrize("delay", [0, 1, 10, 100])
def test_strict_output_never_exceeds_the_delayed_input(kind, delay):
    r = tdpa(kind, delay=delay, pc="strict")
    assert r.stable and r.metrics["contact_samples"] > 50
    assert r.metrics["strict_violations"] == 0  # the assumption |dx - v dt| <= a_max dt^2 held
    gap_m, gap_s = port_gaps(r, delay)
    assert gap_m.max() <= ROUND and gap_s.max() <= ROUND
    assert r.metrics["max_port_violation"] <= ROUND and r.metrics["min_observer_m"] >= -ROUND
    assert r.metrics["port_violation_bound"] == 0.0
    # Not vacuous: energy did flow through both ports.
    assert r.metrics["E_out_s"] > 0.1 and r.metrics["E_in_m"] > 0.1


#: Measured max_port_violation of the predictive controller in these runs (seed contact sine, Ke = 3000
#: N/m, 4 s): 0 for PP (to rounding) and up to 5.2e-3 J for PF (N = 100); the stated bound has headroom over both.
PREDICTIVE_BOUND = 1e-2


@pytest.mark.parametrize("kind", ["pf", "pp"])
@pytest.mark.parametrize("delay", [0, 1, 10, 100])
def test_predictive_overshoot_within_its_bound(kind, delay):
    r = tdpa(kind, delay=delay, pc="predictive")
    s = r.signals
    assert r.stable and r.metrics["contact_samples"] > 50
    for gap, side in zip(port_gaps(r, delay), "ms"):
        bound = prediction_excess(s[f"tau_{side}"], s[f"x_{side}"], s[f"v_{side}"], dt=DT, eps=0.0)
        assert np.all(gap <= bound + ROUND)  # the derived per-sample bound (core/couplings/tdpa.py), sample by sample
    assert r.metrics["max_port_violation"] <= PREDICTIVE_BOUND


def test_strict_counts_the_samples_where_its_assumption_fails():
    """a_max far below the real accelerations: the count is what the trace says, and only the bound holds."""
    r = tdpa("pf", delay=10, pc="strict", a_max=1.0)
    s = r.signals
    eps = 1.0 * DT * DT
    count = sum(int(np.count_nonzero(np.abs(np.diff(s[f"x_{c}"]) - s[f"v_{c}"][:-1] * DT) > eps)) for c in "ms")
    assert r.metrics["strict_violations"] == count > 0
    for gap, side in zip(port_gaps(r, 10), "ms"):
        bound = prediction_excess(s[f"tau_{side}"], s[f"x_{side}"], s[f"v_{side}"], dt=DT, eps=eps)
        assert np.all(gap <= bound + ROUND)


@settings(max_examples=8, derandomize=True, deadline=None)
@given(kind=st.sampled_from(["pf", "pp"]), delay=st.integers(0, 80), k_s=st.floats(10.0, 200.0),
       b_s=st.floats(0.0, 100.0), ke=st.floats(200.0, 10000.0), pc=st.sampled_from(["predictive", "strict"]))
def test_port_inequality_property(kind, delay, k_s, b_s, ke, pc):
    """Over delays, gains and stiffness: E_out - E_in,other(k-N) <= the prediction-error bound, which is 0
    for the strict variant whenever its assumption held."""
    r = tdpa(kind, delay=delay, pc=pc, ke=ke, duration=3.0, k_s=k_s, b_s=b_s)
    s, eps = r.signals, (r.experiment.architecture.a_max * DT * DT if pc == "strict" else 0.0)
    for gap, side in zip(port_gaps(r, delay), "ms"):
        bound = prediction_excess(s[f"tau_{side}"], s[f"x_{side}"], s[f"v_{side}"], dt=DT, eps=eps)
        assert np.all(gap <= bound + ROUND)
        if pc == "strict" and r.metrics["strict_violations"] == 0:
            assert gap.max() <= ROUND


# --------------------------------------------------------------------------------------------------------
# Behaviour: a stiff wall across a long delay


def run_config(name: str, *overrides: str):
    return simulate(config.load(CONFIGS / f"{name}.yaml", list(overrides)))


def generated_energy(result) -> float:
    """Net energy the two-port (controllers + channel) put into the devices over the run [J]."""
    s = result.signals
    in_m, out_m = port_energies(s["tau_m"], s["x_m"])
    in_s, out_s = port_energies(s["tau_s"], s["x_s"])
    return float(out_m[-1] + out_s[-1] - in_m[-1] - in_s[-1])


def late(result, name: str, seconds: float = 5.0) -> float:
    s = result.signals
    return float(np.max(np.abs(s[name][s["t"] > s["t"][-1] - seconds])))


def test_plain_pf_diverges_on_the_stiff_wall():
    # Default PF gains (no master damping): the slave is flung more than 2 m off the wall.
    r = run_config("tdpa_off_pf_stiff_wall_delay100", "architecture.b_m=0.0", "sim.bound=2.0")
    assert not r.stable and "diverged" in r.reason
    # With the master damping tdpa_pf uses: a limit cycle that never decays, fed by generated energy. It stays
    # bounded, and is not stable: a sustained oscillation.
    r = run_config("tdpa_off_pf_stiff_wall_delay100")
    assert not r.stable and r.stability == "oscillating", r.metrics["stability_reason"]
    assert late(r, "v_m") > 2.0 and late(r, "f_e") > 50.0
    assert generated_energy(r) > 100.0


@pytest.mark.parametrize("variant", ["tdpa_pf_stiff_wall_delay100", "tdpa_pf_stiff_wall_delay100_strict"])
def test_tdpa_holds_the_stiff_wall(variant):
    r = run_config(variant, "sim.bound=2.0")
    if variant.endswith("_strict"):
        # The strict PC keeps the slave bouncing on the wall to the end of the 20 s (f_e from 0 to ~43 N,
        # about 0.17 m/s RMS over the last 5 s): bounded and passive, not at rest. Whether the classifier
        # calls that slow, chaotic bouncing a sustained oscillation or a decaying one sits at its threshold
        # (0.79 x the window before, against 0.8; docs/tdpa.md), so the test asserts the motion itself.
        assert not r.metrics["stability_reason"].startswith(("at rest", "settled")), r.metrics["stability_reason"]
        assert late(r, "f_e") > 30.0 and late(r, "v_m") > 0.2
    else:
        assert r.stability == "settled", r.metrics["stability_reason"]
        assert late(r, "v_m") < 0.05
    assert late(r, "v_m") < 1.0  # the master is no longer thrown about (plain PF: > 2 m/s)
    assert np.max(np.abs(r.signals["x_s"])) < 0.85  # the slave stays near the wall at 0.8 m
    assert generated_energy(r) <= r.metrics["max_port_violation"] + ROUND  # passive up to the overshoot
    if variant.endswith("strict"):
        assert r.metrics["max_port_violation"] <= ROUND and r.metrics["strict_violations"] == 0


def test_pf_without_master_damping_cannot_move_the_slave():
    """The documented limitation: PF's master port takes in no energy in free motion (f_e = 0)."""
    r = tdpa("pf", delay=10, pc="predictive", b_m=0.0, duration=1.0)
    assert np.max(np.abs(r.signals["x_s"])) < 1e-3 < np.max(np.abs(r.signals["x_m"]))
