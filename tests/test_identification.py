"""Tests for teleop_mj.motor.identification and teleop_mj.motor.dc_motor (docs/algorithms.md §5.2)."""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj.motor import dc_motor as dm
from teleop_mj.motor import identification as idf
from teleop_mj.errors import DivergenceError

DT = 1e-3
TRUE = dm.DCMotorParameters()  # the seed's k = 15.226487, tau = 1.212946


@pytest.fixture(scope="module")
def motor_run() -> dm.MotorRecording:
    rng = np.random.default_rng(20240611)
    volts = dm.random_steps(15000, dt=DT, amplitude=2.0, hold_s=0.5, rng=rng)
    return dm.simulate_dc_motor(volts, dt=DT, parameters=TRUE, noise_std=1e-4, rng=rng)


def random_regression(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(n, 2)) * [30.0, 5.0]
    y = phi @ np.array([0.08, 0.066]) + rng.normal(0.0, 0.05, n)
    return phi, y


# ------------------------------------------------------------------------------------------ MuJoCo motor


def test_model_fields_follow_from_k_and_tau() -> None:
    p = dm.DCMotorParameters(k=7.0, tau=0.3, damping=2e-3)
    m = dm.load_dc_motor(p, dt=2**-10)
    assert m.opt.timestep == 2**-10
    assert m.body_inertia[m.body("rotor").id][2] == pytest.approx(0.3 * 2e-3, rel=1e-12)
    assert m.dof_damping[0] == pytest.approx(2e-3, rel=1e-12)
    assert m.actuator_gear[0, 0] == pytest.approx(7.0 * 2e-3, rel=1e-12)


def test_mujoco_motor_obeys_first_order_model() -> None:
    p = dm.DCMotorParameters(k=7.0, tau=0.3)
    volts = np.r_[np.full(1500, 1.5), np.full(1500, -0.5)]
    rec = dm.simulate_dc_motor(volts, dt=DT, parameters=p, counts_per_rev=None)
    # exactly tau dw/dt + w = k V at every sample (qacc is the right-hand derivative under V(i))
    np.testing.assert_allclose(p.tau * rec.acceleration + rec.velocity, p.k * volts, atol=1e-9)
    # and (RK4, V held over the step) velocity and angle are the exact zero-order-hold response
    w = idf.simulate_motor_velocity(k=p.k, tau=p.tau, voltage=volts, dt=DT)
    np.testing.assert_allclose(rec.velocity, w, rtol=0, atol=1e-8)
    np.testing.assert_allclose(rec.true_position, _exact_zoh_motor(volts, k=p.k, tau=p.tau, dt=DT), rtol=0, atol=1e-8)
    assert rec.velocity[1499] == pytest.approx(p.k * 1.5 * (1 - math.exp(-1.499 / 0.3)), rel=1e-9)


def test_encoder_is_quantised_and_noise_is_seeded() -> None:
    volts = np.full(500, 1.0)
    a = dm.simulate_dc_motor(volts, dt=DT, noise_std=1e-3, rng=np.random.default_rng(1))
    b = dm.simulate_dc_motor(volts, dt=DT, noise_std=1e-3, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a.position, b.position)
    res = 2 * math.pi / 196608
    np.testing.assert_allclose(a.position / res, np.round(a.position / res), atol=1e-6)
    assert 0.5e-3 < np.std(a.position - a.true_position) < 2e-3
    with pytest.raises(ValueError, match="rng"):
        dm.simulate_dc_motor(volts, noise_std=1e-3)
    with pytest.raises(ValueError, match="24 V"):
        dm.simulate_dc_motor(np.full(3, 30.0))


# ------------------------------------------------------------------------------------------ LS / RLS


def test_least_squares_recovers_motor_parameters_within_one_percent(motor_run: dm.MotorRecording) -> None:
    reg = idf.motor_regressors(t=motor_run.t, voltage=motor_run.voltage, position=motor_run.position,
                               estimator="rts", r=1e-8, cutoff_hz=5.0)
    ls = idf.least_squares(reg.phi, reg.y)
    assert ls.k == pytest.approx(TRUE.k, rel=0.01)
    assert ls.tau == pytest.approx(TRUE.tau, rel=0.01)
    assert ls.r2 > 0.99
    rls = idf.recursive_least_squares(reg.phi, reg.y, lam=1.0, delta=1e6)
    assert rls.k == pytest.approx(TRUE.k, rel=0.01) and rls.tau == pytest.approx(TRUE.tau, rel=0.01)


def test_seed_default_kalman_tuning_biases_the_estimate(motor_run: dm.MotorRecording) -> None:
    # q = 1000, r = 1 low-passes omega and domega (~0.5 Hz) but not V: a documented pitfall, not a feature
    seed = {**idf.PRESETS["seed"].as_kwargs(), "estimator": "kf_ss"}
    reg = idf.motor_regressors(t=motor_run.t, voltage=motor_run.voltage, position=motor_run.position, **seed)
    ls = idf.least_squares(reg.phi, reg.y)
    assert abs(ls.k / TRUE.k - 1.0) > 0.2


def _ridge(phi, y, *, lam, delta, beta0):
    n = len(y)
    w = lam ** (n - 1 - np.arange(n))  # lambda^(n-j), j = 1..n
    A = (phi * w[:, None]).T @ phi + lam**n / delta * np.eye(2)
    b = (phi * w[:, None]).T @ y + lam**n / delta * beta0
    return np.linalg.solve(A, b)


@pytest.mark.parametrize(("lam", "beta0"), [(1.0, (0.0, 0.0)), (1.0, (0.3, -0.2)), (0.995, (0.1, 0.1))])
def test_rls_equals_closed_form_regularised_least_squares(lam: float, beta0: tuple[float, float]) -> None:
    phi, y = random_regression(600, seed=3)
    b0 = np.array(beta0)
    rls = idf.recursive_least_squares(phi, y, lam=lam, delta=0.5, beta0=b0)
    ref = _ridge(phi, y, lam=lam, delta=0.5, beta0=b0)
    np.testing.assert_allclose(rls.beta, ref, rtol=1e-10)
    # and along the way
    np.testing.assert_allclose(rls.trajectory[99], _ridge(phi[:100], y[:100], lam=lam, delta=0.5, beta0=b0),
                               rtol=1e-10)


def test_rls_tends_to_batch_least_squares_as_delta_grows() -> None:
    phi, y = random_regression(300, seed=4)
    ls = idf.least_squares(phi, y).beta
    errs = [np.linalg.norm(idf.recursive_least_squares(phi, y, delta=d).beta - ls) for d in (1e-3, 1e-1, 1e1, 1e3)]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 1e-7 * np.linalg.norm(ls)


def test_rls_forgetting_tracks_a_parameter_change() -> None:
    rng = np.random.default_rng(5)
    phi = rng.normal(size=(4000, 2))
    beta = np.where(np.arange(4000)[:, None] < 2000, [1.0, 2.0], [1.5, 1.0])
    y = np.sum(phi * beta, axis=1) + rng.normal(0, 0.01, 4000)
    forget = idf.recursive_least_squares(phi, y, lam=0.98)
    remember = idf.recursive_least_squares(phi, y, lam=1.0)
    np.testing.assert_allclose(forget.beta, [1.5, 1.0], atol=0.02)
    assert np.max(np.abs(remember.beta - [1.5, 1.0])) > 0.2


def test_rls_rejects_bad_options() -> None:
    phi, y = random_regression(10, seed=6)
    with pytest.raises(ValueError, match="lam"):
        idf.recursive_least_squares(phi, y, lam=1.5)
    with pytest.raises(ValueError, match="delta"):
        idf.recursive_least_squares(phi, y, delta=0.0)


# ------------------------------------------------------------------------------------------ gradient law


@pytest.fixture(scope="module")
def exact_motor_data() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    volts = dm.random_steps(12000, dt=DT, amplitude=2.0, hold_s=0.5, rng=rng)
    rec = dm.simulate_dc_motor(volts, dt=DT, counts_per_rev=None)
    return np.column_stack([rec.acceleration, rec.velocity]), volts


def test_gradient_law_with_small_gain_converges(exact_motor_data) -> None:
    phi, volts = exact_motor_data
    bound = idf.gradient_gain_bound(phi, dt=DT)
    res = idf.gradient_adaptive(phi, volts, gain=0.5 * bound, dt=DT)
    assert not res.diverged and res.violations == 0 and res.max_step_gain < 2.0
    assert res.k == pytest.approx(TRUE.k, rel=1e-3) and res.tau == pytest.approx(TRUE.tau, rel=1e-3)


def test_gradient_law_past_the_bound_is_reported_as_diverged(exact_motor_data) -> None:
    phi, volts = exact_motor_data
    bound = idf.gradient_gain_bound(phi, dt=DT)
    res = idf.gradient_adaptive(phi, volts, gain=3.0 * bound, dt=DT)
    assert res.diverged and res.violations > 0 and res.max_step_gain >= 2.0
    assert math.isnan(res.k) and math.isnan(res.tau)  # it blew up: no number is reported
    assert "exceeded" in res.reason and "step gain" in res.reason
    with pytest.raises(DivergenceError, match="diverged"):
        idf.gradient_adaptive(phi, volts, gain=3.0 * bound, dt=DT, raise_on_divergence=True)


def test_gradient_bound_is_sharp_at_two() -> None:
    phi = np.array([[3.0, 4.0]] * 5)  # |phi|^2 = 25
    y = np.ones(5)
    bound = idf.gradient_gain_bound(phi, dt=0.01)
    assert bound == pytest.approx(8.0)
    assert not idf.gradient_adaptive(phi, y, gain=bound * (1 - 1e-9), dt=0.01).diverged
    just_past = idf.gradient_adaptive(phi, y, gain=bound * (1 + 1e-9), dt=0.01)
    assert just_past.diverged and just_past.violations == 5 and math.isfinite(just_past.k)


def test_normalised_gradient_law_converges_with_a_large_gain(exact_motor_data) -> None:
    phi, volts = exact_motor_data
    res = idf.gradient_adaptive(phi, volts, gain=500.0, dt=DT, normalized=True)
    plain = idf.gradient_adaptive(phi, volts, gain=500.0, dt=DT)
    assert res.method == "adaptive_normalized" and not res.diverged
    assert res.k == pytest.approx(TRUE.k, rel=1e-3)
    assert plain.diverged


def test_regressors_need_exactly_one_source() -> None:
    t = np.arange(10) * DT
    with pytest.raises(ValueError, match="exactly one"):
        idf.motor_regressors(t=t, voltage=t)
    with pytest.raises(ValueError, match="'ukf'"):
        idf.motor_regressors(t=t, voltage=t, position=t, estimator="ukf")
    with pytest.raises(ValueError, match="cutoff_hz"):
        idf.motor_regressors(t=t, voltage=t, velocity=t, cutoff_hz=600.0)


def test_regressor_filter_is_applied_to_voltage_too() -> None:
    rec = dm.simulate_dc_motor(dm.prbs(4000, dt=DT, amplitude=1.0, min_hold_s=0.2,
                                       rng=np.random.default_rng(8)), dt=DT, counts_per_rev=None)
    raw = idf.motor_regressors(t=rec.t, voltage=rec.voltage, velocity=rec.velocity, cutoff_hz=None,
                               voltage_timing="sample")
    filt = idf.motor_regressors(t=rec.t, voltage=rec.voltage, velocity=rec.velocity, cutoff_hz=3.0,
                                voltage_timing="sample", trim_cycles=0.0)
    assert not np.allclose(raw.y, filt.y)
    # the same linear filter on both sides keeps the relation (the residual error, ~1 %, is the central
    # difference at the PRBS edges, present without the filter too) ...
    ls = idf.least_squares(filt.phi, filt.y)
    assert ls.k == pytest.approx(TRUE.k, rel=0.015) and ls.tau == pytest.approx(TRUE.tau, rel=0.015)
    # ... while filtering only the regressors breaks it
    one_sided = idf.least_squares(filt.phi, raw.y)
    assert one_sided.k / TRUE.k > 1.2 and one_sided.tau / TRUE.tau > 1.2


# ------------------------------------------------------------------------------------------ presets (issue 12.3)

UNTUNED = dm.DCMotorParameters(k=4.1, tau=0.27)  # a motor nobody tuned the defaults for
RES = 2 * math.pi / 196608  # the motor logs' (and the MuJoCo encoder's) quantisation step [rad]
SHARED_500HZ = [base / "data" / "motor_logs" / "master_slave_500Hz.txt"
                for base in (Path(__file__).resolve().parents[2] / "shared", Path("/work/shared"))]


@pytest.fixture(scope="module")
def untuned_run() -> dm.MotorRecording:
    """20 s of the MuJoCo motor at 500 Hz (like the 500 Hz log), quantised encoder with a little noise."""
    rng = np.random.default_rng(41)
    volts = dm.random_steps(10000, dt=2e-3, amplitude=2.5, hold_s=0.5, rng=rng)
    return dm.simulate_dc_motor(volts, dt=2e-3, parameters=UNTUNED, noise_std=1e-5, rng=rng)


def _ls(rec_t, volts, position, **kwargs) -> idf.IdentificationResult:
    reg = idf.motor_regressors(t=rec_t, voltage=volts, position=position, **kwargs)
    return idf.least_squares(reg.phi, reg.y)


def test_default_preprocessing_recovers_an_untuned_mujoco_motor(untuned_run: dm.MotorRecording) -> None:
    rec = untuned_run
    ls = _ls(rec.t, rec.voltage, rec.position)  # the library defaults = the consistent preset
    # measured: 6e-6 in k, 4e-5 in tau
    assert ls.k == pytest.approx(UNTUNED.k, rel=2e-4) and ls.tau == pytest.approx(UNTUNED.tau, rel=5e-4)
    assert ls.r2 > 0.999
    assert idf.PRESETS[idf.DEFAULT_PRESET] == idf.Preprocessing()
    # pairing V(k) as a sample (the seed's timing) instead of a hold: half a sample late, 0.7 % in tau here
    sample = _ls(rec.t, rec.voltage, rec.position, voltage_timing="sample")
    assert abs(sample.tau / UNTUNED.tau - 1) > 2e-3
    # the seed's pre-processing is far off on this motor, and its fit says so (R^2 < 0.9)
    seed = _ls(rec.t, rec.voltage, rec.position, **idf.PRESETS["seed"].as_kwargs())
    assert abs(seed.k / UNTUNED.k - 1) > 0.3 and seed.r2 < 0.9


def _exact_zoh_motor(volts: np.ndarray, *, k: float, tau: float, dt: float) -> np.ndarray:
    """Angle samples of tau w' + w = k V under a zero-order-held V, by the closed-form discretisation
    (docs/algorithms.md §0, written out here independently of the library): with a = exp(-dt/tau),
    w+ = a w + k (1 - a) V and theta+ = theta + tau (1 - a) w + k (dt - tau (1 - a)) V."""
    a = math.exp(-dt / tau)
    theta = np.zeros(volts.size)
    w = 0.0
    for i in range(volts.size - 1):
        theta[i + 1] = theta[i] + tau * (1 - a) * w + k * (dt - tau * (1 - a)) * volts[i]
        w = a * w + k * (1 - a) * volts[i]
    return theta


def test_exact_zero_order_hold_data_is_identified_to_1e4_and_a_one_sample_shift_is_not() -> None:
    dt = 2e-3
    rng = np.random.default_rng(12)
    volts = dm.random_steps(10000, dt=dt, amplitude=2.5, hold_s=0.5, rng=rng)
    theta = np.round(_exact_zoh_motor(volts, k=UNTUNED.k, tau=UNTUNED.tau, dt=dt) / RES) * RES  # encoder
    t = np.arange(volts.size) * dt
    ls = _ls(t, volts, theta)  # measured: 6e-6 in k, 4e-5 in tau
    assert ls.k == pytest.approx(UNTUNED.k, rel=1e-4) and ls.tau == pytest.approx(UNTUNED.tau, rel=2e-4)
    # V(k-1) paired with the regressors of k (a one-sample shift): 0.7 % off in tau, 0.35 % in k
    previous = np.r_[volts[0], volts[:-1]]
    shifted = _ls(t, previous, theta, voltage_timing="sample")
    assert abs(shifted.tau / UNTUNED.tau - 1) > 3e-3 and abs(shifted.k / UNTUNED.k - 1) > 3e-4
    # and V(k) itself is half a sample late the other way
    late = _ls(t, volts, theta, voltage_timing="sample")
    assert abs(late.tau / UNTUNED.tau - 1) > 3e-3


def test_encoder_resolution_and_r_from_the_quantisation(untuned_run: dm.MotorRecording) -> None:
    y = 0.25 + RES * np.array([0, 0, 3, 5, 4, 4, 9, -2])  # an offset is not a step
    assert idf.encoder_resolution(y) == pytest.approx(RES, rel=1e-9)
    with pytest.raises(ValueError, match="never changes"):
        idf.encoder_resolution(np.full(5, 0.3))
    reg = idf.motor_regressors(t=untuned_run.t, voltage=untuned_run.voltage, position=untuned_run.position)
    assert reg.r == pytest.approx(RES**2 / 12, rel=1e-6) and "step^2/12" in reg.description
    explicit = idf.motor_regressors(t=untuned_run.t, voltage=untuned_run.voltage, position=untuned_run.position,
                                    r=1e-6)
    assert explicit.r == 1e-6 and not np.allclose(explicit.phi, reg.phi)


def test_preprocessing_rejects_unknown_names_and_bad_numbers() -> None:
    with pytest.raises(ValueError, match="'ukf'"):
        idf.Preprocessing(estimator="ukf")
    with pytest.raises(ValueError, match="voltage_timing"):
        idf.Preprocessing(voltage_timing="late")
    with pytest.raises(ValueError, match="cutoff_hz"):
        idf.Preprocessing(cutoff_hz=0.0)
    with pytest.raises(ValueError, match="r must be"):
        idf.Preprocessing(r=-1.0)
    t = np.arange(10) * DT
    with pytest.raises(ValueError, match="voltage_timing"):
        idf.motor_regressors(t=t, voltage=t, velocity=t, voltage_timing="late")


@pytest.mark.skipif(not any(p.is_file() for p in SHARED_500HZ), reason="shared motor logs not on this machine")
def test_seed_preset_reproduces_the_seed_on_the_500hz_master_log() -> None:
    from teleop_mj.io import logs

    path = next(p for p in SHARED_500HZ if p.is_file())
    sig = logs.select_signals(logs.read_table(path), time="TIME", position="M_POS", voltage="M_VOLT")
    seed = _ls(sig.t, sig.voltage, sig.position, **idf.PRESETS["seed"].as_kwargs())
    assert seed.k == pytest.approx(15.68, abs=0.005) and seed.tau == pytest.approx(1.249, abs=5e-4)
    assert seed.r2 < 0.9  # and the fit is poor: the warning the CLI prints
    consistent = _ls(sig.t, sig.voltage, sig.position)
    assert consistent.r2 > 0.9 and consistent.k == pytest.approx(11.25, abs=0.01)
    assert consistent.tau == pytest.approx(0.965, abs=1e-3)
