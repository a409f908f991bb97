"""Tests for teleop_mj.estimation.estimators (docs/algorithms.md §5.1): reference numbers, invariants, and the two forms agreeing."""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj.estimation import estimators as est

DT = 1e-3
MODEL = est.ConstantAccelerationModel(dt=DT)


def simulate_white_jerk(n: int, *, model: est.ConstantAccelerationModel, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample the model itself: jerk w_k ~ N(0, q), y_k = p_k + N(0, r). Returns (truth (n, 3), y (n,))."""
    rng = np.random.default_rng(seed)
    A, b = model.A, model.B[:, 0]
    x = np.zeros((n, 3))
    w = rng.normal(0.0, math.sqrt(model.q), n)
    for k in range(1, n):
        x[k] = A @ x[k - 1] + b * w[k - 1]
    y = x[:, 0] + rng.normal(0.0, math.sqrt(model.r), n)
    return x, y


def rmse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


# ------------------------------------------------------------------------------------------ steady state


def test_steady_state_gain_matches_reference_numbers() -> None:
    ss = est.steady_state_gain(MODEL)
    # docs/algorithms.md §5.1, Ts = 1 ms, q = 1000, R = 1
    np.testing.assert_allclose(ss.gain, [0.0063046, 0.0199369, 0.0315229], atol=6e-8)
    assert ss.spectral_radius == pytest.approx(0.998420, abs=1e-6)
    assert ss.P_prior[0, 0] == pytest.approx(0.006345, abs=1e-6)
    np.testing.assert_allclose(ss.predictor_gain, MODEL.A @ ss.gain, rtol=1e-14)


def test_steady_state_gain_solves_the_riccati_equation() -> None:
    ss = est.steady_state_gain(MODEL)
    A, C, Q, R = MODEL.A, MODEL.C, MODEL.Q, MODEL.R
    P = ss.P_prior
    S = C @ P @ C.T + R
    rhs = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + Q
    np.testing.assert_allclose(rhs, P, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ss.gain, (P @ C.T / S)[:, 0], rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_time_varying_gain_tends_to_steady_state_gain() -> None:
    ss = est.steady_state_gain(MODEL)
    _, y = simulate_white_jerk(8000, model=MODEL, seed=1)
    gains = est.filter_pass(y, MODEL).gain  # the gain sequence does not depend on y
    np.testing.assert_allclose(gains[-1], ss.gain, rtol=1e-9)
    rel = np.max(np.abs(gains - ss.gain) / np.abs(ss.gain), axis=1)
    # docs/algorithms.md §5.1: within 0.1 % after 2007 samples from P0 = 0.1 I (first entry; the convergence
    # overshoots slightly, so it leaves the band again and stays inside from sample 2538 on)
    assert int(np.argmax(rel < 1e-3)) == 2007
    assert np.all(rel[2538:] < 1e-3) and rel[2537] >= 1e-3


def test_gain_depends_only_on_q_over_r() -> None:
    a = est.steady_state_gain(est.ConstantAccelerationModel(dt=DT, q=1000.0, r=1.0))
    b = est.steady_state_gain(est.ConstantAccelerationModel(dt=DT, q=1e5, r=100.0))
    c = est.steady_state_gain(est.ConstantAccelerationModel(dt=DT, q=1e5, r=1.0))
    np.testing.assert_allclose(a.gain, b.gain, rtol=1e-8)
    assert not np.allclose(a.gain, c.gain, rtol=1e-2)


# ------------------------------------------------------------------------------------------ batch forms


def test_predictor_equals_A_times_filter_estimate() -> None:
    _, y = simulate_white_jerk(1500, model=MODEL, seed=2)
    xf = est.kalman_filter(y, MODEL)
    xp = est.kalman_predictor(y, MODEL)
    np.testing.assert_allclose(xp[1:], xf[:-1] @ MODEL.A.T, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(xp[0], [y[0], 0.0, 0.0])
    xf_ss = est.steady_state_filter(y, MODEL)
    xp_ss = est.steady_state_predictor(y, MODEL)
    np.testing.assert_allclose(xp_ss[1:], xf_ss[:-1] @ MODEL.A.T, rtol=0, atol=1e-9)


def test_filter_covariance_is_symmetric_positive_definite() -> None:
    _, y = simulate_white_jerk(500, model=MODEL, seed=3)
    fp = est.filter_pass(y, MODEL)
    np.testing.assert_allclose(fp.P_post, np.swapaxes(fp.P_post, 1, 2), atol=1e-15)
    assert np.all(np.linalg.eigvalsh(fp.P_post) > 0)
    # the measurement update never increases uncertainty
    assert np.all(np.trace(fp.P_post, axis1=1, axis2=2) <= np.trace(fp.P_prior, axis1=1, axis2=2))


def test_steady_state_filter_joins_time_varying_filter() -> None:
    _, y = simulate_white_jerk(12000, model=MODEL, seed=4)
    tv = est.kalman_filter(y, MODEL)
    ss = est.steady_state_filter(y, MODEL)
    # early on they differ (seed Fig. 7), late they coincide
    assert np.max(np.abs(tv[:200, 1] - ss[:200, 1])) > 1e-3
    scale = np.max(np.abs(tv), axis=0)
    np.testing.assert_allclose(tv[-100:] / scale, ss[-100:] / scale, rtol=0, atol=1e-6)


def _reference_rts(fp: est.FilterPass, A: np.ndarray, Q: np.ndarray, *, transpose_factor: bool = True):
    """Independent RTS (docs/algorithms.md §5.1), written from the equations; ``transpose_factor=False`` is the PUB bug."""
    xs, Ps = fp.x_post.copy(), fp.P_post.copy()
    for k in range(len(xs) - 2, -1, -1):
        P_pred = A @ fp.P_post[k] @ A.T + Q
        G = np.linalg.solve(P_pred.T, (fp.P_post[k] @ A.T).T).T  # P(k|k) A^T P(k+1|k)^-1
        xs[k] = fp.x_post[k] + G @ (xs[k + 1] - A @ fp.x_post[k])
        right = G.T if transpose_factor else np.eye(3)
        Ps[k] = fp.P_post[k] + G @ (Ps[k + 1] - P_pred) @ right
    return xs, Ps


def test_rts_matches_independent_implementation_with_gain_transpose() -> None:
    _, y = simulate_white_jerk(400, model=MODEL, seed=5)
    fp = est.filter_pass(y, MODEL)
    xs, Ps = est.rts_smooth_pass(fp, MODEL)
    x_ref, P_ref = _reference_rts(fp, MODEL.A, MODEL.Q)
    np.testing.assert_allclose(xs, x_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(Ps, P_ref, rtol=1e-7, atol=1e-12)
    _, P_bug = _reference_rts(fp, MODEL.A, MODEL.Q, transpose_factor=False)
    assert not np.allclose(Ps, P_bug, rtol=1e-3)  # the check above would catch the missing G^T


def test_smoother_covariance_never_exceeds_filter_covariance() -> None:
    _, y = simulate_white_jerk(1000, model=MODEL, seed=6)
    fp = est.filter_pass(y, MODEL)
    xs, Ps = est.rts_smooth_pass(fp, MODEL)
    # P(k|n) <= P(k|k) in the Loewner order: eigenvalues of the difference are >= 0
    diff_eigs = np.linalg.eigvalsh(fp.P_post - Ps)
    assert np.min(diff_eigs / np.trace(fp.P_post, axis1=1, axis2=2)[:, None]) > -1e-9
    assert np.all(np.trace(Ps, axis1=1, axis2=2) <= np.trace(fp.P_post, axis1=1, axis2=2) * (1 + 1e-12))
    np.testing.assert_array_equal(xs[-1], fp.x_post[-1])  # x(n-1|n) = x(n-1|n-1)


def test_smoother_rmse_lower_than_filter_and_filter_lower_than_differences() -> None:
    truth, y = simulate_white_jerk(4000, model=MODEL, seed=7)
    skip = slice(500, None)  # past the filter's transient
    e_kf = rmse(est.kalman_filter(y, MODEL)[skip], truth[skip])
    e_rts = rmse(est.rts_smoother(y, MODEL)[skip], truth[skip])
    e_eul = rmse(est.euler_lpf(y, dt=DT, cutoff_hz=5.0)[skip], truth[skip])
    assert np.all(e_rts < e_kf)
    assert e_kf[1] < e_eul[1] and e_kf[2] < e_eul[2]


def test_euler_lpf_tracks_a_ramp_with_unit_dc_gain() -> None:
    t = np.arange(4000) * DT
    y = 2.0 * t + 0.5 * t**2  # v = 2 + t, a = 1
    out = est.euler_lpf(y, dt=DT, cutoff_hz=5.0)
    np.testing.assert_array_equal(out[0], [0.0, 0.0, 0.0])
    assert out[-1, 2] == pytest.approx(1.0, rel=1e-3)
    # the first-order LPF lags a ramp by 1/(2 pi fc) s: v_est ~ v(t - lag) (plus the half-sample difference)
    lag = 1.0 / (2 * math.pi * 5.0)
    assert out[-1, 1] == pytest.approx(2.0 + t[-1] - lag - DT / 2, abs=2e-3)
    raw = est.euler_lpf(y, dt=DT, cutoff_hz=None)
    np.testing.assert_allclose(raw[1:, 1], np.diff(y) / DT, rtol=1e-12)


# ------------------------------------------------------------------------------------------ in-loop forms


def _batch(kind: str, y: np.ndarray, cutoff_hz: float | None) -> np.ndarray:
    return {
        "kf": lambda: est.kalman_filter(y, MODEL),
        "kp": lambda: est.kalman_predictor(y, MODEL),
        "kf_ss": lambda: est.steady_state_filter(y, MODEL),
        "kp_ss": lambda: est.steady_state_predictor(y, MODEL),
        "difference": lambda: est.euler_lpf(y, dt=DT, cutoff_hz=cutoff_hz),
    }[kind]()


@pytest.mark.parametrize(
    ("kind", "cutoff_hz"),
    [("kf", None), ("kp", None), ("kf_ss", None), ("kp_ss", None), ("difference", 5.0), ("difference", None)],
)
def test_in_loop_estimator_matches_batch_form(kind: str, cutoff_hz: float | None) -> None:
    truth, y = simulate_white_jerk(3000, model=MODEL, seed=8)
    ref = _batch(kind, y, cutoff_hz)
    e = est.make_estimator(kind, dt=DT, cutoff_hz=cutoff_hz)
    assert isinstance(e, est.Estimator)
    e.reset(float(y[0]))
    out = np.array([e.update(v) for v in y.tolist()])
    scale = np.maximum(np.max(np.abs(ref), axis=0), 1.0)
    np.testing.assert_allclose(out / scale, ref / scale, rtol=0, atol=1e-9)
    # a reset restarts the recursion exactly
    e.reset(float(y[0]))
    again = np.array([e.update(v) for v in y[:50].tolist()])
    np.testing.assert_array_equal(again, out[:50])


@pytest.mark.parametrize("kind", est.ESTIMATOR_KINDS)
def test_in_loop_update_returns_three_plain_floats(kind: str) -> None:
    e = est.make_estimator(kind, dt=DT)
    e.reset(0.25)
    out = e.update(0.5)
    assert len(out) == 3 and all(type(v) is float for v in out)


def test_predictors_return_the_prior_before_using_the_sample() -> None:
    for kind in ("kp", "kp_ss"):
        e = est.make_estimator(kind, dt=DT)
        e.reset(1.0)
        assert e.update(100.0) == (1.0, 0.0, 0.0)  # x(0|-1): y(0) not used yet
        assert e.update(100.0)[0] > 1.0


def test_in_loop_kalman_with_non_default_parameters_matches_filterpy() -> None:
    model = est.ConstantAccelerationModel(dt=5e-4, q=3e4, r=1e-6, p0=2.0)
    rng = np.random.default_rng(9)
    t = np.arange(2000) * model.dt
    y = np.sin(3 * t) + rng.normal(0, 1e-3, t.size)
    ref = est.kalman_filter(y, model)
    e = est.make_estimator("kf", dt=model.dt, q=model.q, r=model.r, p0=model.p0)
    e.reset(float(y[0]))
    out = np.array([e.update(v) for v in y.tolist()])
    scale = np.max(np.abs(ref), axis=0)
    np.testing.assert_allclose(out / scale, ref / scale, rtol=0, atol=1e-9)


def test_make_estimator_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="'kalman'"):
        est.make_estimator("kalman", dt=DT)
    with pytest.raises(ValueError, match="dt"):
        est.make_estimator("kf", dt=0.0)
    with pytest.raises(ValueError, match="r must be"):
        est.make_estimator("kf_ss", dt=DT, r=-1.0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        est.make_estimator("kf", dt=DT, cutoff_hz=5.0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        est.make_estimator("difference", dt=DT, cutoff_hz=float("nan"))
    with pytest.raises(ValueError, match="q must be"):
        est.ConstantAccelerationModel(dt=DT, q=float("inf"))


@pytest.mark.parametrize(("kind", "cutoff_hz"), [("kf", None), ("kp", None), ("kf_ss", None), ("kp_ss", None),
                                                  ("difference", 20.0), ("difference", None)])
def test_the_loop_sensors_run_the_same_recursion_as_make_estimator(kind: str, cutoff_hz: float | None) -> None:
    """One form: the velocity and acceleration the simulation's controllers saw are, bit for bit, what
    make_estimator gives over the measured positions (same kernel, same parameters and prior)."""
    from conftest import experiment
    from teleop_mj.core.loop import Simulation

    estimator = {"type": kind, "q": 2.0e4, "r": 1.0e-6, **({"cutoff_hz": cutoff_hz} if cutoff_hz else {})}
    if kind in ("kf", "kp"):
        estimator["p0"] = 0.5
    side = {"position_noise": 1e-4, "position_resolution": 1e-5, "estimator": estimator}
    if kind == "difference":
        del estimator["q"], estimator["r"]
    sim = Simulation(experiment(architecture={"type": "pp"}, sensors={"master": side, "slave": side},
                                sim={"duration": 0.5, "seed": 2}))
    r = sim.run()
    for s, sensor in (("m", sim.sensor_m), ("s", sim.sensor_s)):
        # what the encoder gave (x_*_meas records the estimator's position, which is not y for a Kalman form)
        y = np.array([sensor.position(k, x) for k, x in enumerate(r.signals[f"x_{s}"].tolist())])
        e = est.make_estimator(kind, dt=r.experiment.sim.dt, cutoff_hz=cutoff_hz,
                               **({k: estimator[k] for k in ("q", "r", "p0") if k in estimator}))
        e.reset(float(y[0]))
        out = np.array([e.update(v) for v in y.tolist()])
        np.testing.assert_array_equal(out[:, 1], r.signals[f"v_{s}_est"])
        np.testing.assert_array_equal(out[:, 2], r.signals[f"a_{s}_est"])
    assert np.any(r.signals["v_m_est"] != r.signals["v_m"])  # estimated, not the true velocity
