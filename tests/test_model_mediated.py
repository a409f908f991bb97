"""Model-mediated teleoperation (``mmt``, docs/algorithms.md §7): the slave's wall fit against its closed
form, the steady state of both sides, the passivity of the master's rendered model, and the channel."""
from __future__ import annotations

import numpy as np
import pytest

from teleop_mj.core.couplings.model_mediated import act_master, model_energy, passivity_margin
from teleop_mj.core.loop import simulate
from conftest import experiment

K_E, B_E, X_E = 200.0, 10.0, 0.8  # the seed's wall (configs/base/seed.yaml)
LOSSY = {"delay": 50, "jitter": {"type": "uniform", "max": 20}, "reorder": True, "loss": 0.3}


def _run(*, channel=None, architecture=None, duration=6.0, **sections):
    exp = experiment(architecture={"type": "mmt", **(architecture or {})}, channel=channel or {"delay": 0},
                     sim={"duration": duration}, **sections)
    r = simulate(exp)
    assert r.reason == "completed", r.reason
    return exp, r


def _ridge_fit(s, *, contact_force, p0, lam):
    """Independent reference of the in-loop RLS (docs/algorithms.md §5.2, closed form): over the recorded
    rows j in contact (f_e(j), the wall force over [j, j+1), against the state of j), theta =
    (sum lam^(n-i) phi phi' + lam^n I / p0)^-1 sum lam^(n-i) phi y, phi = (x_s - x_c, v_s, 1)."""
    f = s["f_e"][:-1]  # row n-1 would be read at sample n, after the run
    rows = np.flatnonzero(f > contact_force)
    x_c = s["x_s"][rows[0]]
    phi = np.column_stack([s["x_s"][rows] - x_c, s["v_s"][rows], np.ones(len(rows))])
    n = len(rows)
    w = lam ** (n - 1 - np.arange(n))
    theta = np.linalg.solve((phi * w[:, None]).T @ phi + lam ** n * np.eye(3) / p0, (phi * w[:, None]).T @ f[rows])
    return theta[0], max(theta[1], 0.0), x_c - theta[2] / theta[0]


@pytest.mark.parametrize("delay", [0, 100])
def test_the_slave_identifies_the_wall(delay):
    """The estimate is the wall of the plant (closed form K_e, B_e, x_e, whatever the delay), and is
    exactly the regularised least squares of the recorded contact data."""
    exp, r = _run(channel={"delay": delay})
    s, a = r.signals, exp.architecture
    k, b, x = s["K_wall_s"][-1], s["B_wall_s"][-1], s["x_wall_s"][-1]
    assert k == pytest.approx(K_E, rel=1e-3) and b == pytest.approx(B_E, rel=1e-2)
    assert x == pytest.approx(X_E, abs=1e-5)
    ref = _ridge_fit(s, contact_force=a.contact_force, p0=a.p0, lam=a.forgetting)
    np.testing.assert_allclose((k, b, x), ref, rtol=1e-9)
    assert (r.metrics["wall_stiffness_estimate"], r.metrics["wall_position_estimate"]) == (k, x)


def test_forgetting_matches_the_weighted_closed_form():
    exp, r = _run(architecture={"forgetting": 0.999, "p0": 1.0e4, "min_samples": 10})
    s, a = r.signals, exp.architecture
    ref = _ridge_fit(s, contact_force=a.contact_force, p0=a.p0, lam=a.forgetting)
    np.testing.assert_allclose((s["K_wall_s"][-1], s["B_wall_s"][-1], s["x_wall_s"][-1]), ref, rtol=1e-7)


def test_no_model_before_min_samples_of_contact():
    exp, r = _run(duration=3.0)
    s = r.signals
    rows = np.flatnonzero(s["f_e"] > exp.architecture.contact_force)
    first = np.flatnonzero(s["K_wall_s"] > 0)[0]
    # Row j is read at sample j + 1; the model is valid once min_samples rows were fitted.
    assert first == rows[exp.architecture.min_samples - 1] + 1
    assert np.all(s["K_wall_m"][:first] == 0) and np.all(s["tau_m"][:first] == 0)


@pytest.mark.parametrize("delay", [0, 100])
def test_the_master_renders_the_wall_at_any_delay(delay):
    """After the master left the rendered wall once, it renders the estimated wall itself: the stiffness the
    operator feels is K_e (not PP's or PF's series K_s K_e / (K_s + K_e)), at any delay."""
    _, r = _run(channel={"delay": delay}, duration=14.0)
    s, t = r.signals, r.signals["t"]
    second = (t > 11.0) & (s["x_m"] > s["x_wall_m"])  # the second contact (the reference's period is 10 s)
    assert np.count_nonzero(second) > 500
    assert np.all(s["K_wall_m"][second] == pytest.approx(K_E, rel=1e-3))
    assert np.all(s["x_wall_m"][second] == pytest.approx(X_E, abs=1e-5))
    np.testing.assert_array_equal(s["tau_m"][second], -s["K_wall_m"][second] * (s["x_m"] - s["x_wall_m"])[second])


@pytest.mark.parametrize("feedforward", [True, False])
@pytest.mark.parametrize("delay", [0, 20])
def test_steady_state_in_contact(feedforward, delay):
    """A constant push f_h: at rest the master balances the rendered spring, x_m = x_r + f_h / K_r, and the
    slave the wall and its PD (+ the model's force at x_m):
    x_s = (k_s x_m + [K^ (x_m - x_e^)] + K_e x_e) / (k_s + K_e), f_e = K_e (x_s - x_e)."""
    f_h = 5.0
    exp, r = _run(channel={"delay": delay}, architecture={"feedforward": feedforward},
                  operator={"type": "force", "profile": {"type": "constant", "value": f_h}})
    s = {k: v[-1] for k, v in r.signals.items()}
    assert abs(s["v_m"]) < 1e-6 and abs(s["v_s"]) < 1e-5
    assert s["x_m"] == pytest.approx(s["x_wall_m"] + f_h / s["K_wall_m"], abs=1e-9)
    k_s = exp.architecture.k_s
    model = s["K_wall_s"] * (s["x_m"] - s["x_wall_s"]) if feedforward else 0.0
    x_s = (k_s * s["x_m"] + model + K_E * X_E) / (k_s + K_E)
    assert s["x_s"] == pytest.approx(x_s, abs=1e-4)
    assert s["f_e"] == pytest.approx(K_E * (s["x_s"] - X_E), rel=2e-3)
    if feedforward:  # the model's force makes the slave track: x_s = x_m when the model is the wall
        assert s["x_s"] == pytest.approx(s["x_m"], abs=1e-4)


@pytest.mark.parametrize("case", [
    {"channel": {"delay": 0}},
    {"channel": {"delay": 100}},
    {"channel": LOSSY},
    {"channel": {"delay": 30}, "environment": {"stiffness": 3000.0, "damping": 20.0}},
], ids=["d0", "d100", "lossy", "stiff"])
def test_the_rendered_model_is_passive(case):
    """§7: A(n) + eps(n) >= 0 for every n (exact, whatever the channel and the estimates), and the margin
    metric is that minimum."""
    _, r = _run(duration=14.0, **case)
    s = r.signals
    np.testing.assert_array_equal(s["E_model_m"], model_energy(s["x_m"], s["tau_m"]))
    margin = passivity_margin(s["x_m"], s["tau_m"], s["K_wall_m"], s["x_wall_m"])
    assert margin.min() >= -1e-12
    assert r.metrics["model_passivity_margin"] == margin.min()
    assert r.metrics["min_model_energy"] == s["E_model_m"].min() < 0  # the sampled spring's ZOH excess
    assert np.any(s["tau_m"] < 0)  # the model was rendered


def test_the_passivity_check_catches_a_model_changed_in_contact():
    """The bound can fail: stiffening the rendered wall 10x while the master is in it, then leaving, hands the
    operator about (1000 - 100) / 2 * 0.01^2 J it never put in."""
    x_in = np.linspace(0.0, 0.01, 101)
    x = np.concatenate([x_in, x_in[::-1][1:]])
    k_r = np.where(np.arange(len(x)) < 101, 100.0, 1000.0)
    x_r = np.zeros(len(x))
    tau = -k_r * np.maximum(x - x_r, 0.0)
    margin = passivity_margin(x, tau, k_r, x_r)
    assert margin.min() == pytest.approx(-0.5 * 900.0 * 0.01 ** 2, rel=0.05)
    steady = np.full(len(x), 100.0)  # the same path without the change: passive
    assert passivity_margin(x, -steady * x, steady, x_r).min() >= 0.0


def test_over_a_lossy_jittery_channel():
    """Delay, jitter, reordering and 30 % loss through the shared channel (the default ``hold``): the slave
    still finds the wall, and the master renders only models the slave sent, from its first on."""
    _, r = _run(channel=LOSSY, duration=14.0)
    s = r.signals
    assert "channel_sm_age" in s and r.stable
    assert s["K_wall_s"][-1] == pytest.approx(K_E, rel=1e-3)
    assert s["x_wall_s"][-1] == pytest.approx(X_E, abs=1e-5)
    rendered = s["K_wall_m"] > 0
    assert np.all(rendered[np.flatnonzero(rendered)[0]:])
    assert set(np.unique(s["K_wall_m"][rendered])) <= set(np.unique(s["K_wall_s"]))


def test_the_master_law_keeps_its_model_and_updates_only_outside_it():
    """act_master alone: an idle (invalid) packet, as ``on_loss: zero`` delivers, leaves the model; a new
    model is taken only at zero penetration, and placed at the master if the master is inside it."""
    s = np.zeros((1, 6))  # one world (w = 0), rows as the engine passes them
    tau, sig = np.zeros((1, 1)), np.zeros((1, 2))
    idle = np.zeros(4)

    def step(x, rx):
        act_master(0, 0, np.zeros((1, 1)), s, np.array([[x, 0.0, 0.0, 0.0]]), rx[None, :], tau, sig)
        return tau[0, 0], sig[0, 0], sig[0, 1]

    assert step(0.9, idle) == (0.0, 0.0, 0.0)  # no model yet: free
    assert step(0.9, np.array([200.0, 10.0, 0.8, 1.0])) == (0.0, 200.0, 0.9)  # inside: the wall at the master
    assert step(0.91, idle) == pytest.approx((-200.0 * 0.01, 200.0, 0.9))  # kept; pushing deeper is felt
    assert step(0.91, np.array([400.0, 0.0, 0.7, 1.0])) == pytest.approx((-2.0, 200.0, 0.9))  # in contact: not now
    assert step(0.85, idle) == (0.0, 400.0, 0.85)  # out of the rendered wall: the new model, at the master
    assert step(0.6, idle) == (0.0, 400.0, 0.7)  # further out: the wall where the slave found it
    assert step(0.75, idle) == pytest.approx((-400.0 * 0.05, 400.0, 0.7))


def test_noisy_sensors():
    """The seed's sensor noise (configs/base/noisy.yaml: 10 µm encoder, 0.1 mm and 0.1 N noise): the fit
    stays within 0.1 % (K) and 0.1 mm (x_e); the spring then acts on the measured position, so the bound
    of §7 is off by about K·(position error)·|dx| per contact sample, far below a millijoule here."""
    noise = {"position_resolution": 1.0e-5, "position_noise": 1.0e-4, "force_noise": 0.1}
    _, r = _run(channel={"delay": 100}, duration=14.0, sensors={"master": noise, "slave": noise})
    s = r.signals
    assert s["K_wall_s"][-1] == pytest.approx(K_E, rel=1e-3)
    assert s["x_wall_s"][-1] == pytest.approx(X_E, abs=1e-4)
    assert -1e-3 < r.metrics["model_passivity_margin"] <= 0.0
