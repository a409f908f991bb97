"""Properties that used to be held only by stored numbers, each stated here against a hand-built reference.

* the contact-force metric counts the contact samples only (a hand-built trace);
* the operator's PID (the compiled law ``core.operator.pid_force``) uses the integral of the errors up to
  k-1 at sample k (docs/algorithms.md §0: the force at k is a function of the state at k; the integral is
  forward Euler over the held samples), and an open-loop profile is sampled at k dt;
* a second, independent check of the continuous delay's sign in the hybrid analysis, of a recorded signal
  in the Rerun file, and of asymmetric delays (``channel.delay_back``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import experiment
from teleop_mj.analysis import hybrid as A
from teleop_mj import config, simulate
from teleop_mj.core.couplings.four_channel import FourChannelGains, Impedance
from teleop_mj.core.metrics import compute_metrics
from teleop_mj.core import operator

# --------------------------------------------------------------------------------------------------------
# Metrics on a hand-built trace


def test_contact_force_rmse_counts_only_the_contact_samples() -> None:
    exp = experiment(environment={"type": "wall", "position": 0.5})
    f_e = np.array([0.0, 0.0, 2.0, 3.0, 0.0, 5.0, 0.0])
    f_h = np.array([10.0, -7.0, 1.0, 3.0, 4.0, 9.0, 100.0])  # large errors off contact must not count
    x_m = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    x_s = np.array([0.0, 0.0, 0.51, 0.52, 0.49, 0.53, 0.2])
    rest = np.zeros(len(f_e))  # the devices at rest: the stability class has nothing to say here
    signals = {"t": np.arange(len(f_e)) * 1e-3, "f_h": f_h, "f_e": f_e, "x_m": x_m, "x_s": x_s, "v_m": rest, "v_s": rest}
    m = compute_metrics(exp, signals, stop_reason="completed")
    # contact samples 2, 3, 5: errors -1, 0, 4
    assert m["contact_samples"] == 3
    assert m["contact_force_rmse"] == pytest.approx(math.sqrt((1.0 + 0.0 + 16.0) / 3.0), rel=1e-15)
    assert m["position_rmse"] == pytest.approx(math.sqrt(np.mean((x_m - x_s) ** 2)), rel=1e-15)
    assert m["max_penetration"] == pytest.approx(0.03, rel=1e-12)


def test_no_contact_gives_no_contact_force_error_and_no_penetration() -> None:
    exp = experiment(environment={"type": "wall", "position": 0.5})
    z = np.zeros(4)
    signals = {"t": np.arange(4) * 1e-3, "f_h": np.ones(4), "f_e": z, "x_m": z, "x_s": z + 0.1, "v_m": z, "v_s": z}
    m = compute_metrics(exp, signals, stop_reason="completed")
    assert m["contact_samples"] == 0 and m["contact_force_rmse"] is None and m["max_penetration"] == 0.0


# --------------------------------------------------------------------------------------------------------
# Operator PID: the integral up to k-1


def _pid(kp: float, ki: float, kd: float, ref: float, dt: float, steps: int) -> operator.Operator:
    cfg = config.PidOperator(type="pid", reference=config.Profile(type="constant", value=ref), kp=kp, ki=ki, kd=kd)
    return operator.create(cfg, dt=dt, steps=steps)


def _forces(human: operator.Operator, x, v, state: np.ndarray) -> list[float]:
    """The compiled law called sample by sample, as the engine calls it (world 0 of one, one axis)."""
    p, s, ref = human.params[None, :], state.reshape(1, -1), human.ref[None, :, :]
    xs, vs, f = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1))
    out = []
    for k in range(len(x)):
        xs[0, 0], vs[0, 0] = x[k], v[k]
        human.law(k, 0, p, s, ref, xs, vs, f)
        out.append(float(f[0, 0]))
    return out


def test_pid_uses_the_integral_of_the_errors_before_k() -> None:
    kp, ki, kd, ref, dt = 3.0, 50.0, 0.7, 1.0, 0.01
    rng = np.random.default_rng(11)
    x = rng.uniform(-1.0, 1.0, 30)
    v = rng.uniform(-2.0, 2.0, 30)
    human = _pid(kp, ki, kd, ref, dt, len(x))
    assert human.law is operator.pid_force and human.state_size == 1
    np.testing.assert_array_equal(human.x_ref, np.full(len(x), ref))
    state = np.zeros(human.state_size)
    got = _forces(human, x, v, state)
    e = ref - x
    integral_before = np.concatenate([[0.0], np.cumsum(e)[:-1]]) * dt  # sum_{j<k} e_j dt
    expected = kp * e + ki * integral_before - kd * v
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    # At k = 0 there is no integral yet: an integral that included e_0 would add ki e_0 dt.
    assert got[0] == pytest.approx(kp * e[0] - kd * v[0], abs=1e-15)
    # the state is the integral of every error so far (forward Euler)
    assert state[0] == pytest.approx(np.sum(e) * dt, rel=1e-12)


def test_pid_state_is_all_it_remembers() -> None:
    """The law keeps nothing between calls but its state vector: a fresh (zero) state restarts the integral."""
    human = _pid(0.0, 10.0, 0.0, 1.0, 0.1, 5)
    z = np.zeros(5)
    first = _forces(human, z, z, np.zeros(1))
    again = _forces(human, z, z, np.zeros(1))
    assert first == again == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])


def test_an_open_loop_force_profile_is_the_profile_sampled_at_k_dt() -> None:
    prof = config.Profile(type="sine", amplitude=2.0, frequency=0.5, offset=1.0, start=0.01)
    human = operator.create(config.ForceOperator(type="force", profile=prof), dt=1e-3, steps=100)
    t = np.arange(100) * 1e-3
    expected = np.where(t >= 0.01, 1.0 + 2.0 * np.sin(2 * np.pi * 0.5 * (t - 0.01)), 1.0)
    assert human.x_ref is None and human.law is operator.profile_force
    got = _forces(human, np.full(100, 9.0), np.full(100, -9.0), np.zeros(1))  # open loop: the state plays no part
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


def test_the_recorded_operator_force_is_the_pid_of_the_recorded_state() -> None:
    """Second, independent form: the whole run's f_h against the PID law applied to its own trace."""
    exp = experiment(architecture={"type": "pp"}, sim={"duration": 1.0})
    s = simulate(exp).signals
    op, dt = exp.operator, exp.sim.dt
    e = s["x_ref"] - s["x_m"]
    integral_before = np.concatenate([[0.0], np.cumsum(e)[:-1]]) * dt
    expected = op.kp * e + op.ki * integral_before - op.kd * s["v_m"]
    np.testing.assert_allclose(s["f_h"], expected, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------------------
# Hybrid analysis: the delay is a lag


PP = FourChannelGains(Impedance(0.5, 0.3), Impedance(2.0, 1.2), Impedance(0.0, 16.0, 10.0),
                      Impedance(0.0, 64.0, 40.0), c1=Impedance(0.0, 64.0, 40.0), c2=0.0, c3=0.0,
                      c4=-Impedance(0.0, 16.0, 10.0))


def test_a_delay_multiplies_pp_position_tracking_by_a_pure_lag() -> None:
    """For PP, H̄21 = -d C_s/(C_s + Z_s) with the delay d only in C_1: H̄21(T)/H̄21(0) = exp(-jωT) exactly,
    a phase *lag* growing with frequency (a sign error would make it a lead)."""
    f = np.geomspace(0.05, 20.0, 50)
    dt, n = 1e-3, 40
    omega = 2 * np.pi * f
    h0 = A.lawrence_matrix(A.channel_operators(PP, omega, dt=dt, delay_samples=0))[:, 1, 0]
    hd = A.lawrence_matrix(A.channel_operators(PP, omega, dt=dt, delay_samples=n))[:, 1, 0]
    ratio = hd / h0
    np.testing.assert_allclose(ratio, np.exp(-2j * np.pi * f * n * dt), rtol=1e-12, atol=1e-12)
    assert np.all(np.angle(ratio[f < 1.0 / (2 * n * dt)]) < 0)


def test_the_continuous_delay_agrees_with_the_exact_sampled_delay_at_low_frequency() -> None:
    """Independent of the closed forms' delay factor: the discrete model's delay is the exact z^-N of the
    simulator's channel. Up to ωT ~ 0.6 rad the two models agree to about 1 %; a delay of the wrong sign
    would differ by |1 - exp(2jωT)| ~ 60 % there."""
    f = np.linspace(0.1, 2.0, 20)
    dt, n = 1e-3, 50
    omega = 2 * np.pi * f
    kw = dict(dt=dt, delay_samples=n)
    cont = A.lawrence_matrix(A.channel_operators(PP, omega, domain="continuous", **kw))
    disc = A.lawrence_matrix(A.channel_operators(PP, omega, domain="discrete", slave_force_latency=0,
                                                 port_velocity="sample", **kw))
    rel = np.abs(cont[:, 1, 0] - disc[:, 1, 0]) / np.abs(disc[:, 1, 0])
    assert rel.max() < 0.02
    flipped = np.abs(cont[:, 1, 0] * np.exp(4j * np.pi * f * n * dt) - disc[:, 1, 0]) / np.abs(disc[:, 1, 0])
    assert flipped[-1] > 0.3  # the test can tell the two signs apart


# --------------------------------------------------------------------------------------------------------
# Recording: every signal read back as written


def test_write_rrd_round_trips_every_signal_exactly(tmp_path: Path) -> None:
    """Second form, independent of the CLI: synthetic signals (base, architecture-specific and channel
    ones) through :func:`write_rrd`, read back with Rerun's chunk reader, equal bit for bit and on the
    same sim_time stamps."""
    import rerun.chunk as rc

    from teleop_mj.output import recording

    rng = np.random.default_rng(5)
    n, dt = 257, 1e-3
    signals = {"t": np.arange(n) * dt}
    for name in ("x_m", "x_s", "v_m", "f_h", "f_e", "tau_s", "H_m", "E_channel", "channel_ms_age"):
        signals[name] = rng.standard_normal(n)
    path = recording.write_rrd(tmp_path / "r.rrd", signals, config_yaml="a: 1\n", metrics={"stable": True},
                               name="roundtrip")
    got: dict[str, list] = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        rb = chunk.to_record_batch()
        if chunk.is_static or "Scalars:scalars" not in rb.schema.names:
            continue
        t = np.asarray(rb.column("sim_time").cast("int64").to_numpy())
        v = np.array([x[0] for x in rb.column("Scalars:scalars").to_pylist()])
        got.setdefault(chunk.entity_path, []).append((t, v))
    for name, values in signals.items():
        if name == "t":
            continue
        parts = got["/" + recording.entity_of(name).lstrip("/")]
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        order = np.argsort(t, kind="stable")
        np.testing.assert_array_equal(t[order], np.round(signals["t"] * 1e9).astype(np.int64), err_msg=name)
        np.testing.assert_array_equal(v[order], values, err_msg=name)


# --------------------------------------------------------------------------------------------------------
# Asymmetric delays through a latency-1 coupling


def test_asymmetric_delays_shift_each_wave_by_its_own_direction() -> None:
    """Scattering PF (latency 1: its lines are delay - 1 long) with 3 samples forward and 9 back: the wave
    the slave uses is the master's, 3 samples late; the master's is the slave's, 9 samples late."""
    exp = experiment(architecture={"type": "scattering_pf"}, channel={"delay": 3, "delay_back": 9},
                     sim={"duration": 0.5})
    s = simulate(exp).signals
    np.testing.assert_array_equal(s["wave_u_s"][3:], s["wave_u_m"][:-3])
    np.testing.assert_array_equal(s["wave_v_m"][9:], s["wave_v_s"][:-9])
    assert np.all(s["wave_u_s"][:3] == 0.0) and np.all(s["wave_v_m"][:9] == 0.0)
    assert np.abs(s["wave_u_m"]).max() > 0 and np.abs(s["wave_v_s"]).max() > 0  # the waves are not trivial
