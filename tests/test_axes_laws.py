"""The wave, two-layer and TDPA laws in d = 3 task axes against their vector reference forms.

Seeded random measurements (not a plant: every branch of the laws is reached, with tanks small enough to
saturate and forces large enough to clip), packets through the reference receiver of
``tests/channel_reference.py`` over a jittery, lossy, reordering line, so that packets merge (summed
fields add) and are held (summed fields zeroed). The kernels' packets go through one receiver, the
references' through another with the same delays and losses: the two sides of each comparison are
independent. Waves compare bit for bit; the two-layer saturations and the TDPA controller are written in
the references as common factors and projections (a different order of operations), so they compare to
1e-12 relative; the tank bookkeeping sums compare to 1e-12 absolute in J.
"""
from __future__ import annotations

import numpy as np
import pytest

from teleop_mj.core.couplings import spec_of
from teleop_mj.core.couplings import tdpa, two_layer, wave
from axes_sides import KernelSide, line, network
from conftest import experiment
import reference_tdpa
import reference_two_layer
import reference_wave

D = 3
STEPS = 600


def _measurements(rng, steps: int, d: int, *, scale: float = 1.0) -> np.ndarray:
    """(steps, 4 d) rows (x, v, a, f): a smooth random walk in x with its velocity, random a and f."""
    v = np.cumsum(rng.normal(scale=0.05 * scale, size=(steps, d)), axis=0)
    x = 0.1 * rng.normal(size=d) + 1e-3 * np.cumsum(v, axis=0)
    a = rng.normal(size=(steps, d))
    f = 5.0 * scale * rng.normal(size=(steps, d))
    return np.hstack([x, v, a, f])


def _wave_experiment(kind: str, **arch):
    return experiment(architecture={"type": f"scattering_{kind}", **arch}, channel={"delay": 6})


@pytest.mark.parametrize("kind,arch", [
    ("pf", {}),
    ("pp", {"wave_filter_hz": 30.0, "drift_gain": 2.0}),
    ("pf", {"b": [10.0, 25.0, 60.0], "b_s": [30.0, 64.0, 90.0], "wave_filter_hz": 20.0, "drift_gain": 1.0}),
    ("pp", {"b": [10.0, 25.0, 60.0], "k_m": [5.0, 10.0, 20.0]}),
], ids=["pf", "pp_filter_drift", "pf_per_axis", "pp_per_axis"])
def test_wave_laws_in_three_axes_match_the_reference_bit_for_bit(kind, arch):
    e = _wave_experiment(kind, **arch)
    spec = spec_of(e.architecture.type)
    p_m, p_s = wave.params(e)
    a = e.architecture
    dt = e.sim.dt
    b = np.broadcast_to(np.asarray(a.b, dtype=float), (D,))
    pole = wave.filter_coefficient(a.wave_filter_hz, dt)
    master = KernelSide(spec.master, p_m, spec.packet_ms, D, spec.packet_sm)
    slave = KernelSide(spec.slave, p_s, spec.packet_sm, D, spec.packet_ms)
    rng = np.random.default_rng(7)
    meas_m, meas_s = _measurements(rng, STEPS, D), _measurements(rng, STEPS, D)
    spec.reset(e, p_m, p_s, master.s[0], slave.s[0], meas_m[0], meas_s[0])
    if kind == "pf":
        ref_m = reference_wave.MasterPFD(reference_wave.GainsD(b=b, dt=dt, a=pole, damping=a.b_m), D)
    else:
        ref_m = reference_wave.MasterPPD(reference_wave.GainsD(b=b, dt=dt, a=pole, damping=a.b_m,
                                                               stiffness=a.k_m), meas_m[0, :D])
    ref_s = reference_wave.SlaveD(reference_wave.GainsD(b=b, dt=dt, a=pole, damping=a.b_s, stiffness=a.k_s,
                                                        drift_gain=a.drift_gain), meas_s[0, :D])
    delays, lost = network(STEPS, delay=e.channel.delay - spec.latency, jitter=4, loss=0.2, seed=3)
    delays_sm, lost_sm = network(STEPS, delay=e.channel.delay - spec.latency, jitter=4, loss=0.2, seed=4)
    k_ms, k_sm = line(spec.packet_ms, D, delays, lost), line(spec.packet_sm, D, delays_sm, lost_sm)
    r_ms, r_sm = line(spec.packet_ms, D, delays, lost), line(spec.packet_sm, D, delays_sm, lost_sm)
    out_m, out_s = np.zeros(2 * D + 1), np.zeros(D + 1)  # the reference's packets, built at k-1
    merged = held = 0
    for k in range(STEPS):
        rx_s = k_ms.transfer(k, master.emit(k, meas_m[k]))
        rx_m = k_sm.transfer(k, slave.emit(k, meas_s[k]))
        want_rx_s, want_rx_m = r_ms.transfer(k, out_m), r_sm.transfer(k, out_s)
        np.testing.assert_array_equal(rx_s, want_rx_s)
        merged += rx_s[2 * D] > 1.0
        held += rx_s[2 * D] == 0.0 and k > 20
        tau_m, sig_m = master.act(k, meas_m[k], rx_m)
        tau_s, sig_s = slave.act(k, meas_s[k], rx_s)
        got_m = ref_m.step(meas_m[k, :D], meas_m[k, D:2 * D], want_rx_m[:D], want_rx_m[D] != 0.0)
        got_s = ref_s.step(meas_s[k, :D], meas_s[k, D:2 * D], want_rx_s[:D], want_rx_s[D:2 * D],
                           want_rx_s[2 * D] != 0.0)
        np.testing.assert_array_equal(tau_m, got_m["tau_m"])
        np.testing.assert_array_equal(tau_s, got_s["tau_s"])
        for name, value in sig_m.items():
            np.testing.assert_array_equal(value, np.atleast_1d(got_m[name]), err_msg=f"{name} at {k}")
        for name, value in sig_s.items():
            np.testing.assert_array_equal(value, np.atleast_1d(got_s[name]), err_msg=f"{name} at {k}")
        out_m = np.concatenate([got_m["wave_u_m"], got_m["x_m"], [1.0]])
        out_s = np.concatenate([got_s["wave_v_s"], [1.0]])
    assert merged > 10 and held > 10  # the line really merged and held packets


@pytest.mark.parametrize("kind,saturation", [("pf", "predictive"), ("pp", "predictive"), ("pf", "strict"),
                                             ("pp", "strict")])
def test_two_layer_laws_in_three_axes_match_the_reference(kind, saturation):
    arch = {"type": f"two_layer_{kind}", "saturation": saturation, "h_m0": 0.05, "h_s0": 0.02, "tau_max": 6.0,
            "alpha": 5.0, "h_d": 0.1, "v_max": 0.08, "beta": 0.05}
    if kind == "pp":
        arch.update(k_m=[10.0, 20.0, 5.0], b_m=[16.0, 8.0, 30.0])
    e = experiment(architecture=arch, channel={"delay": 5})
    spec = spec_of(e.architecture.type)
    p_m, p_s = spec.params(e)
    a, dt = e.architecture, e.sim.dt
    master = KernelSide(spec.master, p_m, spec.packet_ms, D, spec.packet_sm)
    slave = KernelSide(spec.slave, p_s, spec.packet_sm, D, spec.packet_ms)
    rng = np.random.default_rng(11)
    meas_m, meas_s = _measurements(rng, STEPS, D, scale=4.0), _measurements(rng, STEPS, D, scale=4.0)
    spec.reset(e, p_m, p_s, master.s[0], slave.s[0], meas_m[0], meas_s[0])
    common = dict(beta=a.beta, saturation=a.saturation, v_max=a.v_max, tau_max=a.tau_max, dt=dt)
    ref = {"m": reference_two_layer.TankSideD(D, h0=a.h_m0, tlc=True, alpha=a.alpha, h_d=a.h_d, **common),
           "s": reference_two_layer.TankSideD(D, h0=a.h_s0, tlc=False, **common)}
    demand = dict(zip("ms", reference_two_layer.layers_d(a)))
    idle = two_layer.idle_packet(D)
    delays, lost = network(STEPS, delay=4, jitter=5, loss=0.25, seed=5)
    delays_sm, lost_sm = network(STEPS, delay=4, jitter=5, loss=0.25, seed=6)
    k_ms, k_sm = line(spec.packet_ms, D, delays, lost, idle), line(spec.packet_sm, D, delays_sm, lost_sm, idle)
    r_ms, r_sm = line(spec.packet_ms, D, delays, lost, idle), line(spec.packet_sm, D, delays_sm, lost_sm, idle)
    out = {"m": np.array(idle), "s": np.array(idle)}
    remote = {"m": (np.zeros(D),) * 3, "s": (np.zeros(D),) * 3}
    sides = {"m": (master, meas_m), "s": (slave, meas_s)}
    saturated = clipped = 0
    for k in range(STEPS):
        rx = {"s": k_ms.transfer(k, master.emit(k, meas_m[k])), "m": k_sm.transfer(k, slave.emit(k, meas_s[k]))}
        want = {"s": r_ms.transfer(k, out["m"]), "m": r_sm.transfer(k, out["s"])}
        for tag in "ms":
            np.testing.assert_allclose(rx[tag], want[tag], rtol=1e-12, atol=1e-15)
        for tag in "ms":
            kernel, meas = sides[tag]
            tau, sig = kernel.act(k, meas[k], rx[tag])
            side, packet = ref[tag], np.asarray(want[tag])
            x, v, f = meas[k, :D], meas[k, D:2 * D], meas[k, 3 * D:]
            if packet[0] > side.last_seq:
                remote[tag] = (packet[2:2 + D], packet[2 + D:2 + 2 * D], packet[2 + 2 * D:])
            tau_tl = demand[tag](x, v, f, remote[tag])
            want_tau, energy = side.step(x, v, int(packet[0]), packet[1], tau_tl)
            out[tag] = np.concatenate([[k, energy], x, v, f])
            np.testing.assert_allclose(tau, want_tau, rtol=1e-12, atol=1e-12, err_msg=f"tau_{tag} at {k}")
            np.testing.assert_allclose(sig[f"tau_{tag}_tl"], tau_tl, rtol=1e-12, atol=1e-12)
            for name, value in (("H", side.h), ("E_delivered", side.delivered), ("E_sent", side.sent),
                                ("E_received", side.received), ("strict_violations", side.violations),
                                ("strict_deficit", side.violation_work)):
                assert sig[f"{name}_{tag}"][0] == pytest.approx(value, rel=1e-12, abs=1e-12), (name, tag, k)
            saturated += np.any(np.abs(tau - tau_tl) > 1e-9)
            clipped += np.any(np.abs(tau) == a.tau_max)
        assert sig_e_tlc(master) == pytest.approx(ref["m"].tlc_energy, rel=1e-12, abs=1e-12)
    assert saturated > 50 and clipped > 5


def sig_e_tlc(side: KernelSide) -> float:
    return float(side.sig[0, side.side.signal_layout(side.d)["E_tlc"]][0])


def _pd_law(gain_p: float, gain_d: float, force_gain: float | None):
    """A d-axis plain law for the TDPA tests (the four-channel kernels' d-axis form is on another branch):
    PP tau = K (x_r - x) + B (v_r - v); PF master tau = -B v - force_gain f_r."""
    if force_gain is None:
        return lambda meas, rx: gain_p * (np.asarray(rx[0]) - meas[0]) + gain_d * (np.asarray(rx[1]) - meas[1])
    return lambda meas, rx: -gain_d * np.asarray(meas[1]) - force_gain * np.asarray(rx[3])


@pytest.mark.parametrize("pc", ["predictive", "strict"])
def test_tdpa_observer_and_controller_in_three_axes_match_the_reference(pc):
    e = experiment(architecture={"type": "tdpa_pp", "pc": pc, "a_max": 50.0}, channel={"delay": 4})
    spec = spec_of("tdpa_pp")
    p_m, p_s = tdpa.params(e)
    dt, eps = e.sim.dt, tdpa.epsilon(e)
    guard = tdpa.STRICT_GUARD if pc == "strict" else 1.0
    a = e.architecture
    # The master's PD takes energy in (it fills the slave's budget); the slave's demand pushes along its
    # velocity plus a PD (it draws energy), so its controller acts often.
    laws = {"m": _pd_law(a.k_m, a.b_m, None),
            "s": lambda meas, rx: _pd_law(a.k_s, a.b_s, None)(meas, rx) + 3.0 * a.b_s * np.asarray(meas[1])}
    master = KernelSide(spec.master, p_m, spec.packet_ms, D, spec.packet_sm)
    slave = KernelSide(spec.slave, p_s, spec.packet_sm, D, spec.packet_ms)
    rng = np.random.default_rng(13)
    meas = {"m": _measurements(rng, STEPS, D, scale=3.0), "s": _measurements(rng, STEPS, D, scale=3.0)}
    spec.reset(e, p_m, p_s, master.s[0], slave.s[0], meas["m"][0], meas["s"][0])
    ref = {tag: reference_tdpa.ReferenceSideD(laws[tag], dt, eps, guard, meas[tag][0, :D].copy()) for tag in "ms"}
    delays, lost = network(STEPS, delay=4, jitter=4, loss=0.2, seed=8)
    delays_sm, lost_sm = network(STEPS, delay=4, jitter=4, loss=0.2, seed=9)
    k_ms, k_sm = line(spec.packet_ms, D, delays, lost), line(spec.packet_sm, D, delays_sm, lost_sm)
    r_ms, r_sm = line(spec.packet_ms, D, delays, lost), line(spec.packet_sm, D, delays_sm, lost_sm)
    kernels = {"m": master, "s": slave}
    changed = 0
    for k in range(STEPS):
        split = lambda row: (row[:D], row[D:2 * D], row[2 * D:3 * D], row[3 * D:4 * D])  # noqa: E731
        tx = {tag: kernels[tag].emit(k, meas[tag][k]) for tag in "ms"}
        want_tx = {tag: ref[tag].emit(split(meas[tag][k])) for tag in "ms"}
        for tag in "ms":
            assert tx[tag][-1] == pytest.approx(want_tx[tag][4], rel=1e-12, abs=1e-12)
        rx = {"s": k_ms.transfer(k, tx["m"]), "m": k_sm.transfer(k, tx["s"])}
        as_row = lambda t: np.concatenate([*t[:4], [t[4]]])  # noqa: E731
        want_rx = {"s": r_ms.transfer(k, as_row(want_tx["m"])), "m": r_sm.transfer(k, as_row(want_tx["s"]))}
        for tag in "ms":
            kern = kernels[tag]
            row = meas[tag][k]
            # The plain law's demand (d axes) into tau, then the library's controller on it.
            kern.meas[0], kern.rx[0] = row, rx[tag]
            kern.tau[0] = laws[tag](split(row), split(rx[tag]))
            tdpa.control(0, kern.p, kern.s, kern.meas, kern.rx, kern.tau, kern.sig)
            r = want_rx[tag]
            want = ref[tag].act(split(row), (r[:D], r[D:2 * D], r[2 * D:3 * D], r[3 * D:4 * D], r[4 * D]))
            np.testing.assert_allclose(kern.tau[0], want, rtol=1e-12, atol=1e-12, err_msg=f"tau_{tag} at {k}")
            e_in, e_out, obs, tau_tl = ref[tag].signals[-1]
            np.testing.assert_allclose(kern.sig[0, :3], [e_in, e_out, obs], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(kern.sig[0, 3:], tau_tl, rtol=1e-12, atol=1e-12)
            changed += not np.allclose(want, tau_tl)
    assert changed > 50  # the controller acted


def test_the_vector_controller_at_one_axis_is_the_clip():
    """pc_vector's two steps (damper along v, then the strict scaling) give pc_force's clip at d = 1 (to
    round-off: the laws call pc_force there), for every sign of demand and velocity."""
    rng = np.random.default_rng(2)
    meas, tau = np.zeros((1, 4)), np.zeros((1, 1))
    for _ in range(3000):
        t, v = rng.normal(scale=10.0), rng.normal(scale=0.2) * (rng.random() < 0.9)
        budget, eps = rng.normal(scale=1e-3), (1e-4 * rng.random()) * (rng.random() < 0.5)
        meas[0, 1], tau[0, 0] = v, t
        tdpa.pc_vector(0, tau, meas, budget, 1e-3, eps)
        want = tdpa.pc_force(t, budget, v, 1e-3, eps)
        # (a force cut to 0 leaves the round-off of t - alpha v: a few ulps of t)
        assert tau[0, 0] == pytest.approx(want, rel=1e-12, abs=1e-14 * abs(t))
        assert reference_tdpa.pc_vector([t], budget, [v], 1e-3, eps)[0] == pytest.approx(want, rel=1e-12,
                                                                                          abs=1e-14 * abs(t))


def test_the_vector_controller_is_the_projection_and_fits_the_budget():
    """Predictive: tau is tau_TL minus a multiple alpha >= 0 of v, with dt tau . v = b exactly when it acts
    (the Euclidean projection onto the half-space); strict: the worst-case work fits b."""
    rng = np.random.default_rng(4)
    meas, tau = np.zeros((1, 4 * D)), np.zeros((1, D))
    dt = 1e-3
    acted = 0
    for _ in range(2000):
        t, v = rng.normal(scale=10.0, size=D), rng.normal(scale=0.3, size=D)
        budget = abs(rng.normal(scale=1e-3))
        meas[0, D:2 * D], tau[0] = v, t
        tdpa.pc_vector(0, tau, meas, budget, dt, 0.0)
        out = tau[0].copy()
        if dt * np.dot(t, v) > budget:
            acted += 1
            alpha = np.dot(t - out, v) / np.dot(v, v)
            assert alpha >= 0.0
            np.testing.assert_allclose(t - out, alpha * v, rtol=1e-9, atol=1e-12)
            assert dt * np.dot(out, v) == pytest.approx(budget, rel=1e-9, abs=1e-15)
        else:
            np.testing.assert_array_equal(out, t)
        tau[0] = t
        tdpa.pc_vector(0, tau, meas, budget * tdpa.STRICT_GUARD, dt, 2e-5)
        worst = dt * np.dot(tau[0], v) + 2e-5 * np.linalg.norm(tau[0])
        assert worst <= budget * (1 + 1e-12)
    assert acted > 500


def test_the_vector_saturations_at_one_axis_are_the_one_dimensional_ones():
    """two_layer.predictive_vector / strict_vector on one axis give predictive_saturation / strict_saturation
    bit for bit (what keeps 1-DoF results unchanged)."""
    rng = np.random.default_rng(5)
    meas, tau, s = np.zeros((1, 4)), np.zeros((1, 1)), np.zeros((1, 2))
    for _ in range(3000):
        t, v, h = rng.normal(scale=20.0), rng.normal() * (rng.random() < 0.9), rng.normal(scale=0.01)
        meas[0, 1] = v
        tau[0, 0] = t
        two_layer.predictive_vector(0, tau, meas, h, 1e-3)
        assert tau[0, 0] == two_layer.predictive_saturation(t, h, v, 1e-3)
        tau[0, 0] = t
        two_layer.strict_vector(0, tau, meas, h, 2.0, 1e-3, s, 1)
        assert tau[0, 0] == two_layer.strict_saturation(t, h, v, 2.0, 1e-3)
        assert s[0, 1] == two_layer.strict_dissipative(t, v)


def test_per_axis_lists_must_agree_and_match_the_task():
    from teleop_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="one length"):
        experiment(architecture={"type": "scattering_pf", "b": [10.0, 20.0], "b_s": [1.0, 2.0, 3.0]})
    with pytest.raises(ConfigError, match="one length"):
        experiment(architecture={"type": "two_layer_pp", "k_m": [10.0, 20.0], "b_s": [1.0, 2.0, 3.0]})
    e = experiment(architecture={"type": "scattering_pp", "b": [10.0, 20.0, 30.0]}, channel={"delay": 4})
    wave.check_axes(e, 3)
    with pytest.raises(ConfigError, match="architecture.b: 3 per-axis values for a task of 2 axes"):
        wave.check_axes(e, 2)
    p_m, p_s = wave.params(e)
    assert len(p_m) == 7 * 3 + 4 and len(p_s) == 8 * 3 + 4
    # One number for every axis: the 1-DoF row, whatever d.
    e1 = experiment(architecture={"type": "scattering_pp", "b": 20.0}, channel={"delay": 4})
    assert len(wave.params(e1)[0]) == 11
    # A list's axis i equals the 1-DoF row of that axis's numbers.
    e_axis = experiment(architecture={"type": "scattering_pp", "b": 20.0}, channel={"delay": 4})
    row = wave.params(e_axis)[0]  # axis 1 of p_m: b, sqrt(2b), sqrt(2/b) at 1, 3 + 1, 6 + 1; Ts shared at 9
    assert (row[0], row[1], row[2], row[3]) == (p_m[1], p_m[4], p_m[7], p_m[9])


def test_two_layer_per_axis_gains_are_checked_against_the_task():
    from teleop_mj.errors import ConfigError

    e = experiment(architecture={"type": "two_layer_pf", "k_s": [40.0, 50.0, 60.0], "force_gain": [1.0, 0.5, 0.8]},
                   channel={"delay": 4})
    two_layer.check_axes(e, 3)
    with pytest.raises(ConfigError, match="architecture.k_s: 3 per-axis values for a task of 1 axes"):
        two_layer.check_axes(e, 1)
    p_m, p_s = two_layer.params_pf(e)
    assert len(p_m) == len(p_s) == 10 + 2 * 3
    assert list(p_m[9:12]) == [-1.0, -0.5, -0.8] and list(p_s[9:12]) == [40.0, 50.0, 60.0]
    assert p_m[-1] == e.architecture.h_m0 and p_s[-1] == e.architecture.h_s0
