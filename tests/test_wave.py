"""Wave-variable couplings (docs/algorithms.md §2.5 invariants, seed §5): energy identity, passivity of the
wave-domain filter, encoder round trip, static force reflection, direction, reflection coefficients,
the energy-limited drift correction, and the seed §5.3 comparison at 400 samples of delay. The compiled
laws are compared with the independent reference forms of tests/reference_wave.py (seeded random inputs,
and replaying simulated runs)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.errors import ConfigError
from teleop_mj.config import registry
from teleop_mj.core.couplings import wave
from teleop_mj.output.recording import blueprint, panel_of
from teleop_mj.core.couplings import min_delay, spec_of
from teleop_mj.core.loop import simulate
from conftest import CONFIGS, experiment
import reference_wave as ref

TS = 1e-3
B = 25.0
#: Master PD gains that let the scattering PP reach the wall in the seed scenario (as in fig20).
PP_STIFF = {"b_m": 64.0, "k_m": 40.0}


def _arch(name: str, **extra) -> dict:
    return {"type": name, **(PP_STIFF if name == "scattering_pp" else {}), **extra}


def in_flight(s: dict, n: int) -> np.ndarray:
    """(Ts/2) sum_{j=k-N+1}^{k} (u_m(j)^2 + v_s(j)^2): the energy of the waves in the channel at k."""
    q = s["wave_u_m"] ** 2 + s["wave_v_s"] ** 2
    c = np.concatenate([[0.0], np.cumsum(q)])
    k = np.arange(len(q))
    return 0.5 * TS * (c[k + 1] - c[np.maximum(k + 1 - n, 0)])


# ---------------------------------------------------------------------------------------------------------
# Energy (docs/algorithms.md §2.3, §2.4)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
@pytest.mark.parametrize("delay", [1, 10, 200])
def test_channel_energy_equals_the_waves_in_flight(name, delay):
    """Unfiltered: E(k) from the port powers equals (Ts/2) sum of u_m^2 + v_s^2 in flight, in contact."""
    r = simulate(experiment(architecture=_arch(name), channel={"delay": delay}, sim={"duration": 5.0}))
    s = r.signals
    assert r.stable and r.metrics["contact_samples"] > 0
    e, ref = s["E_channel"], in_flight(s, delay)
    assert np.max(ref) > 1e-3  # the channel does carry energy
    np.testing.assert_allclose(e, ref, rtol=0, atol=1e-12 * (1.0 + np.max(ref)))
    # Unfiltered waves arrive exactly N samples later, unchanged.
    np.testing.assert_array_equal(s["wave_u_s"][delay:], s["wave_u_m"][:-delay])
    np.testing.assert_array_equal(s["wave_v_m"][delay:], s["wave_v_s"][:-delay])
    assert r.metrics["min_channel_energy"] == pytest.approx(np.min(e), abs=0)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
@pytest.mark.parametrize("cutoff", [10.0, 100.0])
def test_wave_domain_filter_keeps_the_channel_passive(name, cutoff):
    """Filtered received waves: E(k) >= energy in flight >= 0 at every sample (the filter only dissipates)."""
    r = simulate(experiment(architecture=_arch(name, wave_filter_hz=cutoff), channel={"delay": 10},
                            sim={"duration": 5.0}))
    s = r.signals
    assert r.stable and r.metrics["contact_samples"] > 0
    e, ref = s["E_channel"], in_flight(s, 10)
    assert np.all(e >= ref - 1e-12)
    assert r.metrics["min_channel_energy"] >= -1e-15
    assert e[-1] - ref[-1] > 1e-4  # the filter did dissipate: the test would see an inactive filter
    # Port powers in wave form: E = (Ts/2) sum (u_m^2 - v_m^2) - (u_s^2 - v_s^2), with the waves used.
    p = 0.5 * (s["wave_u_m"] ** 2 - s["wave_v_m"] ** 2 - s["wave_u_s"] ** 2 + s["wave_v_s"] ** 2)
    np.testing.assert_allclose(e, TS * np.cumsum(p), rtol=0, atol=1e-12)


def test_filter_pole_and_unfiltered_identity():
    assert wave.filter_coefficient(None, TS) == 0.0
    assert wave.filter_coefficient(10.0, TS) == pytest.approx(math.exp(-2 * math.pi * 10.0 * TS), rel=1e-15)


def _unchecked(exp: config.Experiment, **arch) -> config.Experiment:
    """``exp`` with architecture keys replaced *without* validation: runs the configs the check rejects."""
    return exp.model_copy(update={"architecture": exp.architecture.model_copy(update=arch)})


def _held_work(s: dict, side: str) -> np.ndarray:
    """sum_{j<k} tau(j) (x(j+1) - x(j)), written as a plain loop (independent of wave.port_energies)."""
    tau, x = s[f"tau_{side}"], s[f"x_{side}"]
    out, acc = [0.0], 0.0
    for j in range(len(x) - 1):
        acc += tau[j] * (x[j + 1] - x[j])
        out.append(acc)
    return np.array(out)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
def test_port_energies_are_the_work_of_the_held_forces(name):
    """E_port_m = -sum tau_m dx_m (into the coupling), E_port_s = sum tau_s dx_s (out of it), per sample,
    in contact; the metrics are their final values and the minimum of the difference."""
    r = simulate(experiment(architecture=_arch(name, wave_filter_hz=10.0), channel={"delay": 10},
                            sim={"duration": 4.0}))
    s, m = r.signals, r.metrics
    assert r.stable and m["contact_samples"] > 0
    e_m, e_s = -_held_work(s, "m"), _held_work(s, "s")
    scale = 1e-12 * (1.0 + np.max(np.abs(e_m)))
    np.testing.assert_allclose(s["E_port_m"], e_m, rtol=0, atol=scale)
    np.testing.assert_allclose(s["E_port_s"], e_s, rtol=0, atol=scale)
    assert e_m[-1] > 1.0 and e_s[-1] > 1.0  # energy did flow through both ports
    assert m["E_port_m"] == pytest.approx(e_m[-1], abs=scale) and m["E_port_s"] == pytest.approx(e_s[-1], abs=scale)
    assert m["min_port_energy"] == pytest.approx(np.min(e_m - e_s), abs=scale)
    # In this stable loop the coupling took more than it gave at every sample (the slave PD dissipates),
    # and more than the sampled channel energy says is stored.
    assert m["min_port_energy"] >= -1e-12 and e_m[-1] - e_s[-1] > s["E_channel"][-1]


def test_issue_case_sampled_energy_says_absorbed_while_the_held_forces_deliver():
    """Issue 12.4: b = 1100 N s/m (above the master's sampled-loop bound, so rejected by the config check;
    run here unchecked). The run diverges at 0.058 s; E_channel (sampled power) stays >= 0 and ends at
    ~+24 400 J while the exact held-force work shows the coupling delivered ~19 240 J to the master."""
    base = config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml")
    with pytest.raises(ConfigError):
        config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml", ["architecture.b=1100"])
    r = simulate(_unchecked(base, b=1100.0))
    s, m = r.signals, r.metrics
    assert not r.stable and m["steps"] == 59  # diverged at t = 0.058 s
    assert m["min_channel_energy"] == 0.0 and s["E_channel"][-1] == pytest.approx(24_397, rel=1e-3)
    assert s["E_port_m"][-1] == pytest.approx(-19_243, rel=1e-3)  # the master got energy, sample exact
    assert m["min_port_energy"] < -1e4


@pytest.mark.parametrize("integrator,substeps", [("implicitfast", 1), ("euler", 1), ("rk4", 1), ("implicitfast", 4)])
def test_master_loop_bound_is_where_the_held_damping_destabilises_the_master(integrator, substeps):
    """master_loop_bound against MuJoCo: a scattering PF master driven open loop (constant 1 N), free slave,
    400 samples of delay, so no wave returns within the samples checked. At 0.99 of the bound the
    Nyquist oscillation decays (|lambda| ~ 0.98 per sample); at 1.01 it grows (~1.02)."""
    mass, damping = 0.5, 5.0
    bound = wave.master_loop_bound(mass, damping, TS, integrator=integrator, substeps=substeps)
    if (integrator, substeps) == ("implicitfast", 1):
        assert bound == pytest.approx(2 * mass / TS + damping, rel=1e-12)
    exp = experiment(architecture={"type": "scattering_pf"}, channel={"delay": 400},
                     environment={"type": "none"}, sim={"duration": 0.8, "integrator": integrator,
                                                         "substeps": substeps},
                     operator={"type": "force", "profile": {"type": "constant", "value": 1.0}})
    rate = {}
    for frac in (0.99, 1.01):
        s = simulate(_unchecked(exp, b=frac * bound)).signals
        dv = np.abs(np.diff(s["v_m"]))  # the alternating (Nyquist) part of the velocity
        rate[frac] = (dv[290:300].max() / dv[10:20].max()) ** (1 / 280)  # growth per sample
    assert 0.97 < rate[0.99] < 0.99 and 1.01 < rate[1.01] < 1.03
    ok = _unchecked(exp, b=0.99 * bound)
    config.load_dict(ok.model_dump(mode="json"))  # accepted
    with pytest.raises(ConfigError, match=r"^architecture\.b: b = "):
        config.load_dict(_unchecked(exp, b=1.01 * bound).model_dump(mode="json"))


def test_master_loop_check_counts_every_held_damping():
    """b + b_m (PF), 2 b with matching on both ends, and the operator's kd; PP's b B_m/(b + G_m) < B_m."""
    assert config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml", ["architecture.b=960"])
    for extra, start in [(["architecture.b=966"], "architecture.b: b + operator.kd = 1006"),
                         (["architecture.b=600", "architecture.b_m=400"], "architecture.b: b + b_m + operator.kd"),
                         (["architecture.b=490", "architecture.impedance_matching=both"],
                          "architecture.b: 2 b (b_m = b, impedance_matching: both) + operator.kd"),
                         (["operator.kd=990"], "architecture.b: b + operator.kd = 1015")]:
        with pytest.raises(ConfigError) as info:
            config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml", extra)
        assert str(info.value).startswith(start), str(info.value)
    # A lighter or faster-sampled master moves the bound: 2 M/dt + D.
    assert config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml", ["architecture.b=1100", "master.mass=0.6"])
    with pytest.raises(ConfigError):
        config.load(CONFIGS / "fig15_scattering_pf_contact_sine.yaml", ["architecture.b=500", "master.mass=0.2"])
    # PP: the master PD in series with the wave termination holds at most B_m on v_m, whatever b.
    assert config.load(CONFIGS / "fig20_scattering_pp_contact_sine.yaml", ["architecture.b=5000"])


def _nyquist_crossing(**arch) -> float:
    """The b where nyquist_gain crosses 1 in the seed scenario (bisection)."""
    lo, hi = 25.0, 960.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        e = experiment(architecture={"type": "scattering_pf", "b": mid, **arch}, channel={"delay": 10})
        lo, hi = (mid, hi) if wave.nyquist_gain(e) < 1.0 else (lo, mid)
    return lo


def test_nyquist_gain_closed_form_and_the_divergence_it_predicts():
    """Seed scenario, PF: at z = -1 the master (0.5 kg, 5 N s/m, PID operator) is the negative impedance
    -b_bar and the slave termination Z_s(-1) ~ 65 N s/m < b, so |L(-1)| = 1 at b* = sqrt(b_bar Z_s(-1)),
    ~250 N s/m, a quarter of the master's local bound. Below it (0.97 b*) the loop stays bounded, above it
    (1.1 b*) it diverges, at short and long delays alike (docs/scattering.md)."""
    dt, kp, ki, kd = TS, 400.0, 100.0, 40.0

    def inv_p(mass, damping):  # 1/P(-1) = -(1 + alpha)/beta, implicit damping, one step
        return -(2.0 * mass + dt * damping) / dt

    b_bar = -(inv_p(0.5, 5.0) + kd + kp * dt / 2 - ki * dt * dt / 4)
    pd_s = 64.0 + 40.0 * dt / 2
    z_free = 1.0 / (1.0 / pd_s + 1.0 / inv_p(2.0, 10.0))
    z_contact = 1.0 / (1.0 / pd_s + 1.0 / (inv_p(2.0, 10.0) + 10.0 + 200.0 * dt / 2))
    b_star = math.sqrt(b_bar * min(z_free, z_contact))
    assert _nyquist_crossing() == pytest.approx(b_star, rel=1e-9)
    assert 240.0 < b_star < 260.0 and b_star < 0.3 * wave.master_loop_bound(0.5, 5.0, dt)
    for delay, duration in ((2, 2.0), (10, 4.0)):
        exp = experiment(architecture={"type": "scattering_pf", "b": 0.97 * b_star}, channel={"delay": delay},
                         sim={"duration": duration})
        r = simulate(exp)
        assert r.stable and r.metrics["wave_nyquist_gain"] < 1.0
        assert r.metrics["wave_nyquist_gain"] == pytest.approx(wave.nyquist_gain(exp), rel=1e-12)
        r = simulate(experiment(architecture={"type": "scattering_pf", "b": 1.1 * b_star}, channel={"delay": delay},
                                sim={"duration": duration}))
        assert not r.stable and r.metrics["wave_nyquist_gain"] > 1.0
        # The sampled channel energy still says "passive" while the held forces generate energy.
        assert r.metrics["min_channel_energy"] >= 0.0 and r.metrics["min_port_energy"] < -1.0


def test_slave_impedance_matching_raises_the_nyquist_crossing():
    """B_s = b makes Gamma_s(-1) ~ 0: the crossing moves from ~250 to ~777 N s/m (measured thresholds at
    N = 1..13: 781-798), still below the master's local bound of 965 N s/m (with the operator's kd)."""
    matched = _nyquist_crossing(impedance_matching="slave")
    assert 700.0 < matched < 965.0 - 100.0
    r = simulate(experiment(architecture={"type": "scattering_pf", "b": 0.97 * matched,
                                          "impedance_matching": "slave"}, channel={"delay": 3}, sim={"duration": 2.0}))
    assert r.stable
    r = simulate(experiment(architecture={"type": "scattering_pf", "b": 1.05 * matched,
                                          "impedance_matching": "slave"}, channel={"delay": 3}, sim={"duration": 2.0}))
    assert not r.stable


def test_rejected_b_is_exit_2_and_writes_nothing(tmp_path):
    from teleop_mj.cli import main

    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "fig15_scattering_pf_contact_sine.yaml"), "--set", "architecture.b=1100",
                 "--out", str(out)]) == 2
    assert not out.exists()


# ---------------------------------------------------------------------------------------------------------
# Encoders and decoders (docs/algorithms.md §2.1, §2.5)


def test_reference_encoders_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(200):
        b = float(rng.uniform(0.5, 200.0))
        xdot, w, f, c, g = (float(x) for x in rng.normal(size=5) * [1.0, 3.0, 20.0, 10.0, 1.0])
        f_m, u_m = ref.pf_master(xdot, w, b)
        assert ref.encode(f_m, xdot, b) == pytest.approx((u_m, w), abs=1e-12)
        xd, u_m = ref.pp_master(f, w, b)
        assert ref.encode(f, xd, b) == pytest.approx((u_m, w), abs=1e-12)
        g = abs(g) * 50.0
        f_s, xd_s, v_s = ref.slave_port(w, c, g, b)
        assert ref.encode(f_s, xd_s, b) == pytest.approx((w, v_s), abs=1e-12)
        # The PD loop the closed form solves: F_s = G_s xdot_sd + c_s.
        assert f_s == pytest.approx(g * xd_s + c, abs=1e-9)
        # F xdot = (u^2 - v^2)/2 at a port.
        u, v = ref.encode(f, xdot, b)
        assert f * xdot == pytest.approx(0.5 * (u * u - v * v), abs=1e-9)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
def test_re_encoding_the_trace_returns_the_waves(name):
    """From the recorded (tau, port velocity): F_m = -tau_m, F_s = tau_s re-encode to the recorded waves."""
    r = simulate(experiment(architecture=_arch(name, wave_filter_hz=10.0), channel={"delay": 10},
                            sim={"duration": 4.0}))
    s = r.signals
    xdot_m = s["v_m"] if name == "scattering_pf" else s["v_md"]
    u_m, v_m = ref.encode(-s["tau_m"], xdot_m, B)
    np.testing.assert_allclose(u_m, s["wave_u_m"], atol=1e-11)
    np.testing.assert_allclose(v_m, s["wave_v_m"], atol=1e-11)
    u_s, v_s = ref.encode(s["tau_s"], s["v_sd"], B)
    np.testing.assert_allclose(u_s, s["wave_u_s"], atol=1e-11)
    np.testing.assert_allclose(v_s, s["wave_v_s"], atol=1e-11)


# ---------------------------------------------------------------------------------------------------------
# Static reflection and direction (docs/algorithms.md §2.5)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
@pytest.mark.parametrize("delay", [10, 100])
def test_static_contact_force_reaches_the_master(name, delay):
    """A constant operator force into the wall: at rest, f_h = F_m = F_s = f_e (the channel passes force)."""
    f = 20.0
    r = simulate(experiment(architecture=_arch(name), channel={"delay": delay}, sim={"duration": 30.0},
                            operator={"type": "force", "profile": {"type": "constant", "value": f}}))
    s = r.signals
    assert r.stable
    assert abs(s["v_s"][-1]) < 1e-6 and abs(s["v_m"][-1]) < 1e-6
    assert s["f_e"][-1] == pytest.approx(f, rel=1e-4)
    assert -s["tau_m"][-1] == pytest.approx(s["tau_s"][-1], rel=1e-4)  # F_m = F_s
    assert s["tau_s"][-1] == pytest.approx(f, rel=1e-4)
    assert s["x_s"][-1] == pytest.approx(0.8 + f / 200.0, rel=1e-3)


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
def test_free_motion_slave_follows_in_the_same_direction(name):
    delay = 10
    r = simulate(experiment(architecture=_arch(name), environment={"type": "none"}, channel={"delay": delay},
                            sim={"duration": 10.0}))
    s = r.signals
    assert r.stable
    assert np.corrcoef(s["x_m"], s["x_s"])[0, 1] > 0.97
    # xdot_m > 0 gives xdot_sd > 0, N samples later (wherever the master moves noticeably).
    moving = np.abs(s["v_m"][:-delay]) > 0.05
    assert np.mean(np.sign(s["v_sd"][delay:][moving]) == np.sign(s["v_m"][:-delay][moving])) > 0.99
    assert np.max(s["x_s"]) > 0.8 * np.max(s["x_m"])


def test_seed_literal_slave_formula_would_drive_the_slave_backwards():
    """docs/algorithms.md §2.2: solving the seed's definitions literally, xdot_r = (F_r - sqrt(2b) u_r)/b, a
    positive master wave (master moving forward, F_s = 0) commands a negative slave velocity; §2.1 does not."""
    u_s = ref.pf_master(0.5, 0.0, B)[1]  # master moving at +0.5 m/s, nothing returned yet
    literal = (0.0 - math.sqrt(2 * B) * u_s) / B
    _, clean, _ = ref.slave_port(u_s, 0.0, 0.0, B)  # G_s = 0, c_s = 0: F_s = 0
    assert literal < 0 < clean
    assert clean == pytest.approx(1.0)  # an unloaded end (F_s = 0, Gamma = -1) doubles the velocity


# ---------------------------------------------------------------------------------------------------------
# Reflections and impedance matching (docs/algorithms.md §2.4)


class _Sides:
    """The compiled laws of one experiment's coupling, driven by hand: parameters, reset state, buffers."""

    def __init__(self, exp: config.Experiment, meas_m=(0.0,) * 4, meas_s=(0.0,) * 4) -> None:
        self.spec = spec_of(exp.architecture.type)
        self.p_m, self.p_s = self.spec.params(exp)
        self.s_m = np.zeros(len(self.spec.master.state))
        self.s_s = np.zeros(len(self.spec.slave.state))
        self.spec.reset(exp, self.p_m, self.p_s, self.s_m, self.s_s, np.array(meas_m, float), np.array(meas_s, float))
        self.tau = np.zeros(1)
        self.sig_m = np.zeros(len(self.spec.master.signals))
        self.sig_s = np.zeros(len(self.spec.slave.signals))

    def master(self, k: int, meas, rx) -> dict:
        # w = 0 on (1, n) views of the 1-D buffers, so the law mutates this object's state
        self.spec.master.act(k, 0, self.p_m[None, :], self.s_m[None, :], np.array(meas, float)[None, :],
                             np.array(rx, float)[None, :], self.tau[None, :], self.sig_m[None, :])
        return {"tau_m": self.tau[0], **dict(zip(self.spec.master.signals, self.sig_m))}

    def slave(self, k: int, meas, rx) -> dict:
        self.spec.slave.act(k, 0, self.p_s[None, :], self.s_s[None, :], np.array(meas, float)[None, :],
                            np.array(rx, float)[None, :], self.tau[None, :], self.sig_s[None, :])
        return {"tau_s": self.tau[0], **dict(zip(self.spec.slave.signals, self.sig_s))}


def _clamped_slave(matching: str, k_s: float, u: list[float]) -> np.ndarray:
    """Drive the slave law of scattering_pf with fresh waves u; the slave is held at x = v = 0."""
    arch = {"type": "scattering_pf", "k_s": k_s, "impedance_matching": matching}
    sides = _Sides(experiment(architecture=arch, channel={"delay": 1}, sim={"duration": 0.01}))
    zero = (0.0, 0.0, 0.0, 0.0)
    return np.array([sides.slave(k, zero, (uk, 0.0, 1.0))["wave_v_s"] for k, uk in enumerate(u)])


@pytest.mark.parametrize("matching,gamma", [("none", (64.0 - B) / (64.0 + B)), ("slave", 0.0)])
def test_clamped_slave_reflects_with_gamma(matching, gamma):
    """Pure damping termination (K_s = 0): v_s = Gamma u_s sample by sample, Gamma = (B_s - b)/(B_s + b)."""
    u = np.random.default_rng(1).normal(size=500).tolist()
    v = _clamped_slave(matching, 0.0, u)
    np.testing.assert_allclose(v, gamma * np.asarray(u), atol=1e-12)
    assert ref.reflection(64.0, B) == pytest.approx((64.0 - B) / (64.0 + B))


@pytest.mark.parametrize("matching", ["none", "slave"])
def test_clamped_pd_slave_reflection_at_high_frequency(matching):
    """With K_s = 40, the termination is Z(z) = B_s + K_s Ts z/(z - 1); at Nyquist Z = B_s + K_s Ts/2 and
    |v_s/u_s| -> |Z - b|/(Z + b): ~0.44 unmatched, ~4e-4 with B_s = b."""
    n = 20000
    u = [(-1.0) ** k for k in range(n)]
    v = _clamped_slave(matching, 40.0, u)
    tail = slice(n - 2000, n)
    nyq = np.asarray(u)[tail]
    ratio = float(np.dot(v[tail], nyq) / np.dot(nyq, nyq))  # Nyquist component, rejects the slow transient
    b_s = 64.0 if matching == "none" else B
    z = b_s + 40.0 * TS / 2
    assert ratio == pytest.approx(ref.reflection(z, B), rel=1e-3, abs=1e-6)
    if matching == "slave":
        assert abs(ratio) < 1e-3


def test_matched_pp_master_absorbs_waves():
    """scattering_pp with impedance_matching both and K_m = 0: a held master returns no wave (u_m = 0)."""
    exp = experiment(architecture={"type": "scattering_pp", "k_m": 0.0, "impedance_matching": "both"},
                     channel={"delay": 1}, sim={"duration": 0.01})
    sides = _Sides(exp)
    waves = np.random.default_rng(2).normal(size=100)
    u_m = [sides.master(k, (0.0,) * 4, (w, 1.0))["wave_u_m"] for k, w in enumerate(waves)]
    np.testing.assert_allclose(u_m, 0.0, atol=1e-12)
    # The test can fail: unmatched (B_m = 16 != b), the held master reflects.
    sides = _Sides(experiment(architecture={"type": "scattering_pp", "k_m": 0.0}, channel={"delay": 1}))
    u_m = [sides.master(k, (0.0,) * 4, (w, 1.0))["wave_u_m"] for k, w in enumerate(waves)]
    np.testing.assert_allclose(u_m, ref.reflection(16.0, B) * waves, atol=1e-12)


def test_matching_owns_its_gains():
    with pytest.raises(ConfigError, match="architecture.b_s"):
        experiment(architecture={"type": "scattering_pf", "impedance_matching": "slave", "b_s": 30.0})
    with pytest.raises(ConfigError, match="channel.delay"):
        experiment(architecture={"type": "scattering_pp"}, channel={"delay": 0})


# ---------------------------------------------------------------------------------------------------------
# Position drift (docs/algorithms.md §2.4, fix 2)


def test_limit_correction_never_grows_the_wave():
    rng = np.random.default_rng(3)
    clipped = 0
    for u, d in rng.normal(size=(1000, 2)) * [1.0, 2.0]:
        out = wave.limit_correction(float(u), float(d))  # the compiled helper the slave law calls
        assert abs(out) <= abs(u)
        assert out == ref.limit_correction(float(u), float(d))
        if abs(u + d) <= abs(u):
            assert out == u + d
        else:
            clipped += 1
            assert abs(out) == abs(u)
    assert 100 < clipped < 900  # both branches were exercised


def test_drift_correction_is_passive_and_reduces_the_offset():
    """Fig. 23 scenario (400 samples): lambda_d = 1/s keeps E >= energy in flight and cuts the final
    x_m(k - N) - x_sd(k) by more than half."""
    path = CONFIGS / "fig23_scattering_pf_delay400.yaml"

    def drift(lam: float):
        r = simulate(config.load(path, [f"architecture.drift_gain={lam}"]))
        s = r.signals
        x_sd = s["x_s"][0] + TS * np.cumsum(s["v_sd"])
        return r, s, s["x_m"][-401] - x_sd[-1]

    _, _, d0 = drift(0.0)
    r, s, d1 = drift(1.0)
    assert r.stable
    assert np.all(s["E_channel"] >= in_flight(s, 400) - 1e-12)
    assert abs(d0) > 0.05 and abs(d1) < 0.5 * abs(d0)


# ---------------------------------------------------------------------------------------------------------
# Seed §5.3: 400 samples of delay


def test_plain_pf_diverges_at_400_samples_where_scattering_pf_settles():
    pf = simulate(config.load(CONFIGS / "fig23_pf_delay400.yaml"))
    assert not pf.stable and not pf.metrics["stable"] and "diverged" in pf.reason
    sc = simulate(config.load(CONFIGS / "fig23_scattering_pf_delay400.yaml"))
    s = sc.signals
    assert sc.stable
    assert np.max(np.abs(s["x_m"])) < 2.5 and np.max(np.abs(s["x_s"])) < 2.5
    last = slice(-2000, None)
    assert np.ptp(s["x_m"][last]) < 0.01 and np.ptp(s["x_s"][last]) < 0.01  # settled in contact
    assert s["f_e"][-1] > 0 and s["f_e"][-1] == pytest.approx(s["f_h"][-1], rel=0.02)
    assert sc.metrics["min_channel_energy"] >= 0.0
    # The same operator and wall with the seed's 10-sample delay: plain PF is fine, so it is the delay.
    assert simulate(config.load(CONFIGS / "fig23_pf_delay400.yaml", ["channel.delay=10"])).stable


# ---------------------------------------------------------------------------------------------------------
# Recording


def _origins(node) -> set[str]:
    out = set()
    origin = getattr(node, "origin", None)
    if origin is not None:
        out.add(str(origin))
    for child in getattr(node, "contents", None) or ():
        out |= _origins(child)
    return out


def test_wave_signals_land_in_the_waves_and_energy_panels():
    r = simulate(experiment(architecture={"type": "scattering_pf"}, channel={"delay": 10}, sim={"duration": 0.2}))
    names = [n for n in r.signals if n.startswith(("wave_", "E_"))]
    assert sorted(names) == ["E_channel", "E_port_m", "E_port_s", "wave_u_m", "wave_u_s", "wave_v_m", "wave_v_s"]
    panels = {panel_of(n) for n in r.signals if n != "t"}
    assert {panel_of(n) for n in names} == {"waves", "energy"}
    origins = _origins(blueprint(panels).root_container)
    assert {"plots/waves", "plots/energy"} <= {o.strip("/") for o in origins}


# ---------------------------------------------------------------------------------------------------------
# The compiled laws against the reference forms (tests/reference_wave.py)


def _gains(exp: config.Experiment, side: str) -> ref.Gains:
    """The reference's gains, from the config (not from the kernels' parameter vectors)."""
    a = exp.architecture
    pole = math.exp(-2.0 * math.pi * a.wave_filter_hz * TS) if a.wave_filter_hz else 0.0
    filtered = a.wave_filter_at in ("both", side)
    if side == "slave":
        damping = a.b if a.impedance_matching != "none" else a.b_s
        return ref.Gains(a.b, TS, pole if filtered else 0.0, damping, a.k_s, a.drift_gain, a.naive_hold)
    damping = a.b if a.impedance_matching == "both" else a.b_m
    stiffness = a.k_m if a.type == "scattering_pp" else 0.0
    return ref.Gains(a.b, TS, pole if filtered else 0.0, damping, stiffness, 0.0, a.naive_hold)


_VARIANTS = [
    {},
    {"wave_filter_hz": 15.0},
    {"wave_filter_hz": 40.0, "wave_filter_at": "slave", "drift_gain": 3.0},
    {"wave_filter_hz": 40.0, "wave_filter_at": "master", "impedance_matching": "slave", "naive_hold": True},
    {"impedance_matching": "both", "drift_gain": 0.5, "b": 60.0},
]


@pytest.mark.parametrize("name", ["scattering_pf", "scattering_pp"])
@pytest.mark.parametrize("variant", range(len(_VARIANTS)))
def test_compiled_laws_match_the_reference_on_random_inputs(name, variant):
    """300 samples of seeded random measurements and packets (a third of them re-delivered, fresh = 0)
    through both compiled sides and the reference: same forces, waves, port velocities and powers,
    sample by sample (the state carried between samples included)."""
    exp = experiment(architecture={"type": name, **_VARIANTS[variant]}, channel={"delay": 5})
    rng = np.random.default_rng(100 + variant)
    x_m0, x_s0 = rng.normal(size=2) * 0.1
    sides = _Sides(exp, (x_m0, 0.0, 0.0, 0.0), (x_s0, 0.0, 0.0, 0.0))
    slave = ref.Slave(_gains(exp, "slave"), x_s0)
    master = (ref.MasterPF(_gains(exp, "master")) if name == "scattering_pf"
              else ref.MasterPP(_gains(exp, "master"), x_m0))
    tx = np.zeros(3)
    spec = sides.spec
    spec.master.emit(0, 0, sides.p_m[None, :], sides.s_m[None, :], np.zeros((1, 4)), tx[None, :])
    assert tuple(tx) == (0.0, x_m0, 1.0)  # the first packet: no wave yet, the initial position
    used = {True: 0, False: 0}
    for k in range(300):
        x, v, w, fresh, xr = rng.normal(size=5) * [0.2, 0.5, 2.0, 1.0, 0.2]
        fresh = bool(fresh > -0.43)  # ~2/3 fresh
        used[fresh] += 1
        meas = (x, v, rng.normal(), rng.normal())
        got = sides.master(k, meas, (w, float(fresh)))
        want = master.step(x, v, w, fresh)
        for key in spec.master.signals + ("tau_m",):
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-12), (k, key)
        spec.master.emit(k + 1, 0, sides.p_m[None, :], sides.s_m[None, :], np.zeros((1, 4)), tx[None, :])
        assert tx[0] == got["wave_u_m"] and tx[1] == x and tx[2] == 1.0  # sent at the next sample
        got = sides.slave(k, meas, (w, xr, float(fresh)))
        want = slave.step(x, v, w, xr, fresh)
        for key in spec.slave.signals + ("tau_s",):
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-12), (k, key)
        tx2 = np.zeros(2)
        spec.slave.emit(k + 1, 0, sides.p_s[None, :], sides.s_s[None, :], np.zeros((1, 4)), tx2[None, :])
        assert tx2[0] == got["wave_v_s"] and tx2[1] == 1.0
    assert min(used.values()) > 50


@pytest.mark.parametrize("name,overrides", [
    ("fig15_scattering_pf_contact_sine", ["architecture.drift_gain=2", "architecture.wave_filter_at=slave"]),
    ("fig20_scattering_pp_contact_sine", ["architecture.impedance_matching=slave"]),
    ("channel_scattering_pf", []),  # lossy, jittery, reordering line: holds and merges
])
def test_a_run_replays_through_the_reference(name, overrides):
    """A simulated run (ideal sensors, 3 s, in contact) replayed through the reference forms: fed the
    recorded measurements and the waves the other side sent, delivered as the run's channel delivered
    them, they give the recorded forces, waves and port velocities; E_channel is Ts sum (P_m - P_s)."""
    exp = config.load(CONFIGS / f"{name}.yaml", overrides + ["sim.duration=3"])
    r = simulate(exp)
    s, n = r.signals, len(r.signals["t"])
    assert r.stable and (r.metrics["contact_samples"] > 0 or not exp.channel.ideal)
    pp = exp.architecture.type == "scattering_pp"
    master = ref.MasterPP(_gains(exp, "master"), s["x_m"][0]) if pp else ref.MasterPF(_gains(exp, "master"))
    slave = ref.Slave(_gains(exp, "slave"), s["x_s"][0])
    ages = {tag: s.get(f"channel_{tag}_age") for tag in ("ms", "sm")}
    if not exp.channel.ideal:
        age = ages["ms"]
        held = (age[1:] == age[:-1] + 1) & (age[:-1] >= 0)  # no fresh packet: the one in use ages
        assert np.count_nonzero(held) > 0.2 * n  # the line did hold packets (30 % loss, jitter)
    last_seen = {"ms": -1, "sm": -1}

    def received(tag: str, k: int):
        """(j, fresh): the packet in use at k carries what the other side computed at sample j (it is sent
        at j + 1: latency 1), from the constant delay or from the line's recorded age."""
        if ages[tag] is None:
            j = k - exp.channel.delay
        else:
            j = k - int(ages[tag][k]) - 1 if ages[tag][k] >= 0 else -1
        fresh = j > last_seen[tag]
        last_seen[tag] = max(last_seen[tag], j)
        return j, fresh

    out = {key: np.empty(n) for key in ("tau_m", "wave_u_m", "wave_v_m", "P_port_m", "tau_s", "wave_u_s",
                                        "wave_v_s", "v_sd", "P_s", "P_port_s")}
    for k in range(n):
        j, fresh = received("sm", k)  # the slave's wave computed at j reaches the master
        w = s["wave_v_s"][j] if j >= 0 else 0.0
        for key, value in master.step(s["x_m"][k], s["v_m"][k], w, fresh).items():
            if key in out:
                out[key][k] = value
        j, fresh = received("ms", k)
        u, xr = (s["wave_u_m"][j], s["x_m"][j]) if j >= 0 else (0.0, 0.0)
        for key, value in slave.step(s["x_s"][k], s["v_s"][k], u, xr, fresh).items():
            out[key][k] = value
    for key in ("tau_m", "wave_u_m", "wave_v_m", "P_port_m", "tau_s", "wave_u_s", "wave_v_s", "v_sd", "P_port_s"):
        np.testing.assert_allclose(s[key], out[key], rtol=1e-9, atol=1e-9, err_msg=key)
    np.testing.assert_allclose(s["E_channel"], TS * np.cumsum(out["P_port_m"] - out["P_s"]), rtol=0, atol=1e-9)


def test_the_compiled_laws_allocate_nothing():
    """No per-call heap allocation (NRT_MemInfo_alloc) in the laws or their helpers; checked on fresh,
    uncached compilations (numba does not show the code of cached ones), with an allocating law as control."""
    import numba

    from teleop_mj.core.signatures import ACT, EMIT

    def allocates(fn, sig) -> bool:
        ir = "".join(numba.njit(sig, cache=False)(fn).inspect_llvm().values())
        assert "define" in ir
        return "NRT_MemInfo_alloc" in ir

    def control(k, w, p, s, meas, rx, tau, sig):
        tau[w, 0] = np.zeros(2).sum() + p[w, 0]

    assert allocates(control, ACT)
    for law in (wave.act_master_pf, wave.act_master_pp, wave.act_slave):
        assert not allocates(law.py_func, ACT), law.__name__
    for law in (wave.emit_master, wave.emit_slave):
        assert not allocates(law.py_func, EMIT), law.__name__
    for helper in (wave.low_pass, wave.limit_correction):
        assert not allocates(helper.py_func, helper.nopython_signatures[0]), helper.__name__


def test_packet_layouts_say_how_a_lost_wave_is_handled():
    """The fresh flag is the only summed field: merged packets keep the newest wave, a held one has
    fresh = 0 (the laws then use a zero wave); the idle packets are zero; latency 1, hold by default."""
    for spec in (wave.SCATTERING_PF, wave.SCATTERING_PP):
        assert spec.latency == 1 and spec.loss_policy == "hold"
        assert registry.min_delay(spec.name) == min_delay(spec) == 1  # what the config checks: the spec's latency
        assert spec.packet_ms.fields == ("u", "x", "fresh") and spec.packet_ms.summed == ("fresh",)
        assert spec.packet_sm.fields == ("v", "fresh") and spec.packet_sm.summed == ("fresh",)
        assert spec.derived_signals == ("E_channel", "E_port_m", "E_port_s")
    exp = experiment(architecture={"type": "scattering_pf"}, channel={"delay": 2})
    ms, sm = wave.SCATTERING_PF.idle_packets(exp)
    assert not np.any(ms) and not np.any(sm)
    sides = _Sides(exp)
    assert sides.slave(0, (0.0,) * 4, (3.0, 0.0, 0.0))["wave_u_s"] == 0.0  # held: zero wave
    assert sides.slave(1, (0.0,) * 4, (3.0, 0.0, 2.0))["wave_u_s"] == 3.0  # two merged: the newest wave
    naive = _Sides(experiment(architecture={"type": "scattering_pf", "naive_hold": True}, channel={"delay": 2}))
    assert naive.slave(0, (0.0,) * 4, (3.0, 0.0, 0.0))["wave_u_s"] == 3.0  # naive_hold re-uses it


def test_derived_channel_energy_is_the_running_sum_of_the_port_powers():
    """E_channel(k) = E(k-1) + Ts (P_m - F_s xdot_sd)(k), E(-1) = 0, summed in sample order: bit for bit
    the sum a loop forms sample by sample (the form the laws had when one object held both sides)."""
    rng = np.random.default_rng(7)
    n, dt = 500, 1e-3
    sig = {"t": np.arange(n) * dt, "P_port_m": rng.normal(size=n), "tau_s": rng.normal(size=n) * 5,
           "v_sd": rng.normal(size=n), "tau_m": rng.normal(size=n), "x_m": rng.normal(size=n),
           "x_s": rng.normal(size=n)}
    out = wave.derive(sig)
    e, want = 0.0, []
    for k in range(n):
        e += dt * (sig["P_port_m"][k] - sig["tau_s"][k] * sig["v_sd"][k])
        want.append(e)
    assert out["E_channel"].tolist() == want
    np.testing.assert_allclose(out["E_port_m"][1:], -np.cumsum(sig["tau_m"][:-1] * np.diff(sig["x_m"])), atol=1e-12)
    # One sample: no Ts to read from t; zero powers give 0, others say NaN rather than a guess.
    one = {key: v[:1] for key, v in sig.items()}
    assert np.isnan(wave.derive(one)["E_channel"][0])
    one.update(P_port_m=np.zeros(1), tau_s=np.zeros(1))
    assert wave.derive(one)["E_channel"].tolist() == [0.0]
