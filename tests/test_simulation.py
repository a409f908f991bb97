"""The simulator: transparency steady state, exact delay, determinism, divergence, contract over the registry."""
from __future__ import annotations

import numpy as np
import pytest

from teleop_mj.core import couplings
from teleop_mj.core.loop import BASE_SIGNALS, simulate
from conftest import experiment

CONTRACT_METRICS = {"contact_force_rmse", "position_rmse", "max_penetration", "contact_samples", "stable",
                    "steps", "us_per_step"}


@pytest.mark.parametrize("c_mf,c_sf", [(0.0, 0.0), (0.5, -0.3), (1.0, 1.0), (0.0, 2.0)])
def test_transparent_four_channel_static_contact(c_mf, c_sf):
    """Constant operator force F into the wall, no delay: f_e = f_h = F, x_m = x_s = wall + F/Ke."""
    F, ke = 20.0, 200.0
    exp = experiment(
        operator={"type": "force", "profile": {"type": "constant", "value": F}},
        architecture={"type": "four_channel", "transparent": True, "c_mf": c_mf, "c_sf": c_sf},
        sim={"duration": 30.0},
    )
    r = simulate(exp)
    s = r.signals
    assert r.stable
    assert s["f_e"][-1] == pytest.approx(F, rel=1e-6)
    assert s["f_h"][-1] == F
    assert s["x_m"][-1] == pytest.approx(s["x_s"][-1], abs=1e-8)
    assert s["x_s"][-1] == pytest.approx(0.8 + F / ke, rel=1e-3)


def test_pp_static_contact_force_is_the_coupling_spring():
    """PP: in static contact the operator feels K_m (x_m - x_s), and the slave pushes K_s (x_m - x_s)."""
    F = 10.0
    exp = experiment(operator={"type": "force", "profile": {"type": "constant", "value": F}},
                     architecture={"type": "pp"}, sim={"duration": 40.0})
    s = simulate(exp).signals
    gap = s["x_m"][-1] - s["x_s"][-1]
    assert 10.0 * gap == pytest.approx(F, rel=1e-4)  # K_m = 10: master static balance
    assert s["f_e"][-1] == pytest.approx(40.0 * gap, rel=1e-4)  # K_s = 40


@pytest.mark.parametrize("delay", [0, 1, 7, 40])
def test_pp_law_uses_packets_exactly_delay_samples_old(delay):
    """tau_s(k) = B_s (v_m(k-N) - v_s(k)) + K_s (x_m(k-N) - x_s(k)) holds sample by sample."""
    exp = experiment(architecture={"type": "pp"}, channel={"delay": delay}, sim={"duration": 2.0})
    s = simulate(exp).signals
    n = delay
    x_m = np.concatenate([np.zeros(n), s["x_m"][: len(s["x_m"]) - n]])  # idle packet: zeros
    v_m = np.concatenate([np.zeros(n), s["v_m"][: len(s["v_m"]) - n]])
    expected = 64.0 * (v_m - s["v_s"]) + 40.0 * (x_m - s["x_s"])
    np.testing.assert_allclose(s["tau_s"], expected, rtol=0, atol=1e-12)


def test_four_channel_law_uses_every_packet_field_exactly_delay_samples_old():
    """The whole four-channel law over a 5-sample channel, sample by sample: every field of the delayed
    packet (x, v, a, f) enters with its own gain (transparent gains, local force loops on), idle before."""
    n = 5
    exp = experiment(architecture={"type": "four_channel", "c_mf": 0.5, "c_sf": -0.3}, channel={"delay": n},
                     sim={"duration": 2.0})
    s = simulate(exp).signals
    dt = exp.sim.dt
    late = lambda x: np.concatenate([np.zeros(n), x[: len(x) - n]])  # noqa: E731
    # ideal sensors: a = backward difference of v times 1/dt; the slave reads the wall force of [k-1, k)
    a_m = np.diff(s["v_m"], prepend=0.0) * (1.0 / dt)
    a_s = np.diff(s["v_s"], prepend=0.0) * (1.0 / dt)
    f_e = np.concatenate([[0.0], s["f_e"][:-1]])
    m, sl, g = exp.master, exp.slave, 0.9  # docs/algorithms.md §1.2 with gamma = 0.9
    c1 = (g * sl.mass, sl.damping + 64.0, 40.0)
    c4 = (-g * m.mass, -(m.damping + 16.0), -10.0)
    tau_s = (-(64.0 * s["v_s"] + 40.0 * s["x_s"])
             + (c1[0] * late(a_m) + c1[1] * late(s["v_m"]) + c1[2] * late(s["x_m"]))
             + (1.0 - 0.3) * late(s["f_h"]) + 0.3 * f_e)
    tau_m = (-(16.0 * s["v_m"] + 10.0 * s["x_m"])
             - (c4[0] * late(a_s) + c4[1] * late(s["v_s"]) + c4[2] * late(s["x_s"]))
             + 0.5 * s["f_h"] - 1.5 * late(f_e))
    np.testing.assert_allclose(s["tau_s"], tau_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s["tau_m"], tau_m, rtol=0, atol=1e-9)


def test_same_seed_is_bit_identical_and_seed_matters():
    noisy = dict(sensors={"master": {"position_noise": 1e-4, "force_noise": 0.05, "position_resolution": 1e-5},
                          "slave": {"position_noise": 1e-4, "force_noise": 0.05}},
                 architecture={"type": "pp"}, sim={"duration": 3.0, "seed": 7})
    a, b = simulate(experiment(**noisy)), simulate(experiment(**noisy))
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name]), name
    noisy["sim"]["seed"] = 8
    c = simulate(experiment(**noisy))
    assert not np.array_equal(a.signals["x_m_meas"], c.signals["x_m_meas"])


def test_sensor_noise_and_quantisation_statistics():
    q, sigma = 1e-3, 2e-4
    exp = experiment(sensors={"master": {"position_noise": sigma}, "slave": {"position_resolution": q}},
                     architecture={"type": "pp"}, sim={"duration": 5.0, "seed": 3})
    s = simulate(exp).signals
    err = s["x_m_meas"] - s["x_m"]
    assert err.std() == pytest.approx(sigma, rel=0.05)
    assert abs(err.mean()) < 4 * sigma / np.sqrt(len(err))
    steps = s["x_s_meas"] / q
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.max(np.abs(s["x_s_meas"] - s["x_s"])) <= q / 2 + 1e-12


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_full_mass_feedforward_diverges_and_stops_cleanly(gamma):
    """docs/algorithms.md §1.1: gamma in {1, 0.99} with backward-difference accelerations diverges."""
    exp = experiment(architecture={"type": "four_channel", "gamma": gamma})
    r = simulate(exp)
    assert not r.stable and not r.metrics["stable"]
    assert "diverged" in r.reason
    n = r.metrics["steps"]
    assert n < exp.sim.steps
    assert all(len(v) == n for v in r.signals.values())
    assert np.all(np.isfinite(r.signals["x_s"]))


def test_reduced_feedforward_is_bounded():
    r = simulate(experiment(architecture={"type": "four_channel", "gamma": 0.9}))
    assert r.stable and r.metrics["steps"] == 20000


@pytest.mark.parametrize("name", sorted(couplings.registered()))
def test_registry_contract(name):
    """Every architecture: contract signals and metrics, finite, deterministic, stable on its example."""
    entry = couplings.registered()[name]
    sections = {"architecture": {"type": name}, "sim": {"duration": 4.0}}
    for key, value in entry.example.items():
        sections[key] = {**sections.get(key, {}), **value} if isinstance(value, dict) else value
    exp = experiment(**sections)
    a, b = simulate(exp), simulate(exp)
    assert a.stable, a.reason
    for sig in ("t", "x_ref") + BASE_SIGNALS:
        assert sig in a.signals and a.signals[sig].shape == (exp.sim.steps,)
        assert np.all(np.isfinite(a.signals[sig]))
        assert np.array_equal(a.signals[sig], b.signals[sig])
    assert CONTRACT_METRICS <= set(a.metrics)
    # The slave follows the master in the same direction in free motion before contact.
    t = a.signals["t"]
    early = t < 1.0
    assert np.corrcoef(a.signals["x_m"][early], a.signals["x_s"][early])[0, 1] > 0.9


def test_seed_figure_6_raw_differences_are_far_noisier_than_figure_5():
    """Seed figure 6 makes the case for the Kalman filter: from noisy positions (0.1 mm, 10 µm encoder),
    raw backward differences give accelerations buried in noise, and the four-channel's force channels and
    mass feed-forward, which use them, track the contact force far worse than with figure 5's 20 Hz
    low-pass. (Before issue 12.1 figure 6 inherited the low-pass and was bit-identical to figure 5.)"""
    from conftest import CONFIGS
    from teleop_mj import config

    shipped = config.load(CONFIGS / "fig06_four_channel_noise_raw.yaml").sensors
    for side in (shipped.master, shipped.slave):
        assert side.estimator.type == "difference" and side.estimator.cutoff_hz is None
    short = ["sim.duration=2.0"]  # in contact from 0.3 s (the 0.5 Hz unit sine reaches the wall at 0.8 m)
    raw_exp = config.load(CONFIGS / "fig06_four_channel_noise_raw.yaml", short)
    filt, raw = simulate(config.load(CONFIGS / "fig05_four_channel_noise.yaml", short)), simulate(raw_exp)
    assert filt.stable and raw.stable
    # Truly raw: the estimate is the second backward difference of the measured position, exactly
    # (y(-1) = y(0) after reset, so v(0) = 0), on both sides; figure 5's is not.
    dt = raw_exp.sim.dt
    for side in ("m", "s"):
        y = raw.signals[f"x_{side}_meas"]
        v = np.diff(y, prepend=y[0]) * (1.0 / dt)
        a = np.diff(v, prepend=0.0) * (1.0 / dt)
        np.testing.assert_array_equal(raw.signals[f"v_{side}_est"], v)
        np.testing.assert_array_equal(raw.signals[f"a_{side}_est"], a)
        y5 = filt.signals[f"x_{side}_meas"]
        a5 = np.diff(np.diff(y5, prepend=y5[0]) * (1.0 / dt), prepend=0.0) * (1.0 / dt)
        assert np.std(filt.signals[f"a_{side}_est"]) < 0.05 * np.std(a5)
    # The noise floor of a second difference of white noise sigma is sigma sqrt(6) / dt^2 = 245 m/s^2:
    # the raw estimate is at least that; the filtered one is two orders of magnitude below it
    # (measured over the full 10 s: std 838 against 7.6 m/s^2 at the slave; contact-force RMSE 12.15 N
    # against 3.41 N).
    sigma = raw_exp.sensors.slave.position_noise
    floor = sigma * np.sqrt(6.0) / dt**2
    assert np.std(raw.signals["a_s_est"]) > floor > 20 * np.std(filt.signals["a_s_est"])
    assert raw.metrics["contact_force_rmse"] > 3.0 * filt.metrics["contact_force_rmse"]
    assert raw.metrics["contact_samples"] > 0 and filt.metrics["contact_samples"] > 0
