"""Issue 16's passivity acceptance in 3-D: the wave channel energy, the tank bookkeeping and TDPA's port
inequality hold under delay, jitter and loss, on a real MuJoCo plant of two 3-axis Cartesian devices with a
stiff wall on the slave's x axis (``tests/axes_harness.py``; the assertions are ``tests/axes_invariants.py``,
written to take the d-axis engine's signals after the merge). And d = 3 with only axis 0 moving is the
d = 1 run on that axis: identical arithmetic for the wave and two-layer laws (bit for bit), the TDPA
controller to round-off (its vector form reorders the products: docs/algorithms.md §4.1).
"""
from __future__ import annotations

import numpy as np
import pytest

from teleop_mj.core.couplings import tdpa
from axes_harness import WALL, Line, Operator, run
from axes_invariants import tank_bookkeeping, tdpa_port_inequality, wave_channel_energy
from conftest import experiment

BAD = Line(delay=10, jitter=6, loss=0.2, seed=1)
STEPS = 3000


def _touched_the_wall(trace) -> bool:
    return trace.signals["x_s"][:, 0].max() > WALL - 1e-4 and trace.signals["f_e"][:, 0].max() > 1.0


@pytest.mark.parametrize("arch", [{"type": "scattering_pf"},
                                  {"type": "scattering_pp", "wave_filter_hz": 40.0, "drift_gain": 2.0, "k_s": 400.0},
                                  {"type": "scattering_pf", "b": [15.0, 25.0, 40.0]}],
                         ids=["pf", "pp_filter_drift", "pf_per_axis_b"])
def test_wave_channel_energy_in_three_axes_under_delay_jitter_and_loss(arch):
    trace = run(experiment(architecture=arch, channel={"delay": BAD.delay}), steps=STEPS, channel=BAD)
    s = trace.signals
    assert np.isfinite(s["x_s"]).all() and _touched_the_wall(trace)
    assert np.ptp(s["x_s"][:, 1]) > 0.01 and np.ptp(s["x_s"][:, 2]) > 0.005  # all three axes moved
    wave_channel_energy(s)


def test_the_wave_invariant_sees_a_duplicated_wave():
    """naive_hold re-uses a held wave: the assertion fails (the check can fail)."""
    trace = run(experiment(architecture={"type": "scattering_pf", "naive_hold": True}, channel={"delay": 10}),
                steps=STEPS, channel=BAD)
    with pytest.raises(AssertionError, match="used more energy than was sent"):
        wave_channel_energy(trace.signals)


@pytest.mark.parametrize("kind", ["pf", "pp"])
@pytest.mark.parametrize("saturation", ["strict", "predictive"])
def test_tank_bookkeeping_in_three_axes_under_delay_jitter_and_loss(kind, saturation):
    arch = {"type": f"two_layer_{kind}", "saturation": saturation, "v_max": 3.0, "h_m0": 0.5, "h_s0": 0.5,
            "alpha": 2.0, "h_d": 0.5}
    e = experiment(architecture=arch, channel={"delay": BAD.delay})
    trace = run(e, steps=STEPS, channel=BAD)
    s = trace.signals
    assert np.isfinite(s["x_s"]).all() and _touched_the_wall(trace)
    # the layer really limited the demand on some samples, on more than one axis
    limited = np.abs(s["tau_s"] - s["tau_s_tl"]) > 1e-6
    assert limited.any(axis=0).sum() >= 2
    tank_bookkeeping(s, 0.5, 0.5, strict=saturation == "strict")
    if saturation == "strict":
        assert s["strict_deficit_m"][-1] == s["strict_deficit_s"][-1] == 0.0
        assert s["H_m"].min() >= 0.0 and s["H_s"].min() >= 0.0


@pytest.mark.parametrize("pc", ["strict", "predictive"])
def test_tdpa_port_inequality_in_three_axes_under_delay_jitter_and_loss(pc):
    e = experiment(architecture={"type": "tdpa_pp", "pc": pc, "a_max": 400.0}, channel={"delay": BAD.delay})
    trace = run(e, steps=STEPS, channel=BAD)
    s = trace.signals
    assert np.isfinite(s["x_s"]).all() and _touched_the_wall(trace)
    acted = np.abs(s["tau_s"] - s["tau_s_tl"]) > 1e-6
    assert acted.any(axis=0).sum() >= 2  # the controller acted on more than one axis
    eps = tdpa.epsilon(e)
    if pc == "strict":
        # the premise: the sampled accelerations stayed within a_max (counted as the metric counts them)
        assert sum(tdpa.strict_violations(s[f"x_{j}"], s[f"v_{j}"], s[f"x_{j}"][0], dt=trace.dt, eps=eps)
                   for j in "ms") == 0
        tdpa_port_inequality(s)
    else:
        # predictive: any overshoot is within the prediction-excess bound of the module docstring
        bound = max(tdpa.prediction_excess(s[f"tau_{j}"], s[f"x_{j}"], s[f"v_{j}"], dt=trace.dt, eps=0.0)[-1]
                    for j in "ms")
        tdpa_port_inequality(s, tol=bound + 1e-12)


def test_the_tdpa_invariant_sees_an_overdrawn_port():
    """The same run with the controller switched off (an unlimited budget) breaks the inequality: the
    observer records the overdraw and the assertion sees it (the check can fail)."""
    e = experiment(architecture={"type": "tdpa_pp", "pc": "strict", "a_max": 400.0}, channel={"delay": BAD.delay})
    trace = run(e, steps=STEPS, channel=BAD, budget_factor=1e30)
    with pytest.raises(AssertionError, match="E_obs_"):
        tdpa_port_inequality(trace.signals)


ONE_AXIS = Operator(amp=(0.2, 0.0, 0.0))


@pytest.mark.parametrize("arch", [{"type": "scattering_pf", "drift_gain": 1.0},
                                  {"type": "scattering_pp", "wave_filter_hz": 40.0},
                                  {"type": "two_layer_pf", "saturation": "strict", "v_max": 3.0},
                                  {"type": "two_layer_pp", "alpha": 2.0}],
                         ids=["scattering_pf", "scattering_pp", "two_layer_pf", "two_layer_pp"])
def test_three_axes_with_one_moving_is_the_one_axis_run_bit_for_bit(arch):
    e = experiment(architecture=arch, channel={"delay": BAD.delay})
    three = run(e, d=3, steps=STEPS, channel=BAD, operator=ONE_AXIS).signals
    one = run(e, d=1, steps=STEPS, channel=BAD, operator=ONE_AXIS).signals
    assert _touched_the_wall_signals(one)
    for name, value in one.items():
        got = three[name]
        if value.ndim == 2:  # a vector: axis 0 equal, the others at rest
            np.testing.assert_array_equal(got[:, 0], value[:, 0], err_msg=name)
            assert not got[:, 1:].any(), name
        else:
            np.testing.assert_array_equal(got, value, err_msg=name)


def test_three_axes_with_one_moving_is_the_one_axis_run_tdpa():
    e = experiment(architecture={"type": "tdpa_pp", "pc": "strict", "a_max": 400.0}, channel={"delay": BAD.delay})
    three = run(e, d=3, steps=STEPS, channel=BAD, operator=ONE_AXIS).signals
    one = run(e, d=1, steps=STEPS, channel=BAD, operator=ONE_AXIS).signals
    assert _touched_the_wall_signals(one)
    for name in ("x_m", "x_s", "tau_m", "tau_s", "E_obs_m", "E_obs_s"):
        got, want = three[name], one[name]
        got, want = (got[:, 0], want[:, 0]) if want.ndim == 2 else (got, want)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, err_msg=name)
    assert not three["x_s"][:, 1:].any()


def _touched_the_wall_signals(s) -> bool:
    return s["x_s"][:, 0].max() > WALL - 1e-4 and s["f_e"][:, 0].max() > 1.0


def test_the_tank_invariant_sees_a_nanojoule():
    """The bookkeeping assertion is tight: 1e-9 J created on one side is seen (the check can fail)."""
    e = experiment(architecture={"type": "two_layer_pp", "saturation": "strict", "v_max": 3.0},
                   channel={"delay": BAD.delay})
    s = dict(run(e, steps=1000, channel=BAD).signals)
    tank_bookkeeping(s, e.architecture.h_m0, e.architecture.h_s0, strict=True)
    s["H_s"] = s["H_s"] + np.where(np.arange(len(s["H_s"])) > 500, 1e-9, 0.0)
    with pytest.raises(AssertionError, match="bookkeeping residual"):
        tank_bookkeeping(s, e.architecture.h_m0, e.architecture.h_s0, strict=True)
