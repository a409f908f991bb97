"""Which couplings keep their guarantees over a realistic channel (30 % loss, jitter, reordering)."""
from __future__ import annotations

import numpy as np
import pytest

from teleop_mj.core.loop import simulate
from conftest import experiment

BAD = {"delay": 10, "loss": 0.3, "jitter": {"type": "uniform", "max": 8}, "reorder": True}
BURSTY = {"delay": 10, "burst": {"p_enter": 0.05, "p_exit": 0.2}, "jitter": {"type": "uniform", "max": 4}}


@pytest.mark.parametrize("channel", [BAD, BURSTY], ids=["loss30_jitter", "bursty_jitter"])
@pytest.mark.parametrize("arch", ["two_layer_pf", "two_layer_pp"])
def test_two_layer_tank_invariants_over_a_lossy_jittery_channel(arch, channel):
    r = simulate(experiment(architecture={"type": arch, "saturation": "strict", "v_max": 10.0},
                            channel=channel, sim={"duration": 8.0}))
    m, s = r.metrics, r.signals
    assert r.stable
    e0 = m["E_initial"]
    residual = s["H_m"] + s["H_s"] + s["E_flight"] + s["E_delivered_m"] + s["E_delivered_s"] - e0
    assert np.max(np.abs(residual)) < 1e-9 * max(e0, 1.0)
    # The strict premise may fail at a turning point (a reversal inside a sample against a dissipative
    # force), but no sample overdrew its tank, so the guarantee H >= -strict_deficit_bound is H >= 0 here.
    assert m["strict_deficit_bound_m"] == m["strict_deficit_bound_s"] == 0.0
    assert s["H_m"].min() >= 0 and s["H_s"].min() >= 0
    # Passivity: what the actuators delivered never exceeds the initial energy plus what the TLC took in.
    delivered = np.cumsum(s["tau_m"][:-1] * np.diff(s["x_m"]) + s["tau_s"][:-1] * np.diff(s["x_s"]))
    assert delivered.max() <= e0 + s["E_tlc"].max() + 1e-9
    # The channel really was bad: packets were old, and energy was lost in it.
    assert s["channel_sm_age"][1000:].mean() > 10.5
    assert s["E_flight"][-1] > 0.0


@pytest.mark.parametrize("arch", ["scattering_pf", "scattering_pp"])
def test_wave_channel_stays_passive_when_each_wave_is_delivered_at_most_once(arch):
    r = simulate(experiment(architecture={"type": arch}, channel=BAD, sim={"duration": 8.0}))
    assert r.stable
    assert r.signals["E_channel"].min() >= -1e-12
    assert r.metrics["min_channel_energy"] >= -1e-12


def test_naively_held_waves_generate_energy():
    """Re-using the last wave when none arrived duplicates its energy: the channel becomes active."""
    exp = experiment(architecture={"type": "scattering_pf", "naive_hold": True}, channel=BAD,
                     sim={"duration": 8.0})
    assert simulate(exp).signals["E_channel"].min() < -1e-5  # round-off is ~1e-13 J


@pytest.mark.parametrize("arch", ["tdpa_pf", "tdpa_pp"])
def test_tdpa_port_inequality_over_a_lossy_jittery_channel(arch):
    r = simulate(experiment(architecture={"type": arch, "pc": "strict", "b_m": 10.0}, channel=BAD,
                            sim={"duration": 8.0}))
    assert r.stable
    assert r.metrics["strict_violations"] == 0
    assert r.metrics["max_port_violation"] <= 1e-12
