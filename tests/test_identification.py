"""Tests for teleop_mj.identification and teleop_mj.dc_motor (notes §5.2)."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from teleop_mj import dc_motor as dm
from teleop_mj import identification as idf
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
    # and the velocity follows the exact ZOH response up to the implicit-Euler pole error
    w = idf.simulate_motor_velocity(k=p.k, tau=p.tau, voltage=volts, dt=DT)
    np.testing.assert_allclose(rec.velocity, w, rtol=0, atol=2e-3 * p.k * 1.5)
    assert rec.velocity[1499] == pytest.approx(p.k * 1.5 * (1 - math.exp(-1.499 / 0.3)), rel=2e-3)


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
                                voltage_timing="sample")
    assert not np.allclose(raw.y, filt.y)
    # the same linear filter on both sides keeps the relation (the residual error, ~1 %, is the central
    # difference at the PRBS edges, present without the filter too) ...
    ls = idf.least_squares(filt.phi, filt.y)
    assert ls.k == pytest.approx(TRUE.k, rel=0.015) and ls.tau == pytest.approx(TRUE.tau, rel=0.015)
    # ... while filtering only the regressors breaks it
    one_sided = idf.least_squares(filt.phi, raw.y)
    assert one_sided.k / TRUE.k > 1.2 and one_sided.tau / TRUE.tau > 1.2
