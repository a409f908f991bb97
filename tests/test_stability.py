"""Stability classes (settled / oscillating / diverged): the test itself on synthetic traces, against the
analytic boundary of the sampled PF loop on a wall, the cases of issue 12 (point 8), and the device
workspace as the divergence bound."""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.analysis.hybrid import PlantDiscretization, contact_loop_poles
from teleop_mj.errors import ConfigError
from teleop_mj.core.metrics import DECAY_RATIO, MOTION_FLOOR, PEAK_FRACTION, classify_stability
from teleop_mj.core.loop import simulate
from conftest import CONFIGS, experiment

DT = 1e-3
PUSH = {"type": "force", "profile": {"type": "constant", "value": 10.0}}


# ---------------------------------------------------------------------------------------------------------
# The test on synthetic traces (the pure function; windows of 2 s in an 8 s run)


def _classify(v_s: np.ndarray, *, v_m: np.ndarray | None = None, operator=PUSH, stop="completed"):
    exp = experiment(operator=operator, sim={"duration": 8.0})
    n = exp.sim.steps
    assert len(v_s) == n
    return classify_stability(exp, {"v_m": np.zeros(n) if v_m is None else v_m, "v_s": v_s}, stop_reason=stop)


T = np.arange(8000) * DT
LATE = T >= 6.0


def test_sustained_cycle_under_a_constant_input_oscillates():
    c = _classify(0.5 * np.sin(2 * np.pi * 1.3 * T))
    assert c.label == "oscillating" and c.window_s == 2.0 and c.period_s == 0.0
    assert c.late == pytest.approx(0.5 / math.sqrt(2), rel=0.01) and c.late / c.early == pytest.approx(1.0, abs=0.02)
    assert "sustained" in c.reason


@pytest.mark.parametrize("ratio,label", [(0.7, "settled"), (0.9, "oscillating")])
def test_decay_ratio_is_the_boundary(ratio, label):
    """A mode whose RMS shrinks by ``ratio`` per 2 s window: settled just below DECAY_RATIO, not just above."""
    sigma = -math.log(ratio) / 2.0
    c = _classify(5.0 * np.exp(-sigma * T) * np.sin(2 * np.pi * 3.0 * T))
    assert c.late > MOTION_FLOOR
    assert c.late / c.early == pytest.approx(ratio, rel=0.02)
    assert (c.late / c.early < DECAY_RATIO) == (label == "settled")
    assert c.label == label


@pytest.mark.parametrize("amplitudes,label", [
    ((5.5, 5.8, 7.6, 5.8), "oscillating"),  # uneven bounces: last/previous 0.76 < 0.8, but 0.76 of the peak
    ((1.2, 0.3, 0.3, 0.22), "settled"),  # a slow tail after the first response: 0.73 and 0.18 of the peak
])
def test_a_window_ratio_below_the_threshold_is_not_enough_to_settle(amplitudes, label):
    c = _classify(np.repeat(amplitudes, 2000) * math.sqrt(2) * np.sin(2 * np.pi * 3.0 * T))
    assert c.late / c.early == pytest.approx(amplitudes[3] / amplitudes[2], rel=0.01)
    assert c.late / c.early < DECAY_RATIO
    assert c.peak == pytest.approx(max(amplitudes[:3]), rel=0.01)
    assert (c.late / c.peak >= PEAK_FRACTION) == (label == "oscillating") and c.label == label


@pytest.mark.parametrize("rms,label", [(0.7 * MOTION_FLOOR, "settled"), (1.4 * MOTION_FLOOR, "oscillating")])
def test_motion_floor_is_the_boundary(rms, label):
    c = _classify(rms * math.sqrt(2) * np.sin(2 * np.pi * 2.0 * T))
    assert c.late == pytest.approx(rms, rel=0.01) and c.label == label


def test_a_steady_drift_is_not_an_oscillation():
    c = _classify(np.zeros_like(T), v_m=np.full_like(T, 0.3))  # the master creeps at 0.3 m/s
    assert c.label == "settled" and c.late < 1e-12


def test_periodic_input_removes_the_forced_response():
    """With a 0.5 Hz reference the steady state is 2 s-periodic: its harmonics are not an oscillation, a
    1.3 Hz cycle on top is."""
    op = {"type": "pid", "reference": {"type": "sine", "amplitude": 1.0, "frequency": 0.5}}
    forced = 0.8 * np.sin(2 * np.pi * 0.5 * T) + 0.3 * np.sin(2 * np.pi * 1.5 * T + 0.4)
    c = _classify(forced, operator=op)
    assert c.label == "settled" and c.period_s == 2.0 and c.late < 1e-9
    c = _classify(forced + 0.2 * np.sin(2 * np.pi * 1.3 * T), operator=op)
    assert c.label == "oscillating" and c.period_s == 2.0


def test_a_period_that_is_not_a_whole_number_of_samples_is_interpolated():
    op = {"type": "pid", "reference": {"type": "sine", "amplitude": 1.0, "frequency": 0.3}}  # T = 3.333... s
    c = _classify(0.9 * np.sin(2 * np.pi * 0.3 * T), operator=op)
    assert c.label == "settled" and c.period_s == pytest.approx(10 / 3) and c.late < 1e-4


def test_aperiodic_input_is_not_assessed_and_divergence_is_passed_through():
    op = {"type": "pid", "reference": {"type": "chirp", "amplitude": 1.0, "frequency": 0.1, "frequency_end": 2.0}}
    c = _classify(0.5 * np.sin(2 * np.pi * 1.3 * T), operator=op)
    assert c.label == "settled" and "not assessed" in c.reason and math.isnan(c.late)
    c = _classify(np.zeros_like(T), stop="diverged at t = 1.0000 s (sample 1000): x_s = 3 m left ...")
    assert c.label == "diverged" and c.reason.startswith("diverged at t = 1.0000 s")


# ---------------------------------------------------------------------------------------------------------
# The analytic boundary: PF pushed into a wall, sampled loop with z^-N each way


def _pf_on_wall(arch: str, delay: int, stiffness: float, duration: float = 6.0) -> config.Experiment:
    return experiment(
        architecture={"type": arch}, channel={"delay": delay}, operator=PUSH, sim={"duration": duration},
        environment={"type": "wall", "position": 0.05, "stiffness": float(stiffness), "damping": 10.0},
    )


def _radius(arch: str, delay: int, stiffness: float) -> float:
    return float(np.max(np.abs(contact_loop_poles(_pf_on_wall(arch, delay, stiffness)))))


def test_contact_loop_poles_of_a_bare_slave_on_the_wall_match_the_integrator_map():
    """No coupling gains: the poles are the master's free velocity pole and the eigenvalues of the
    MuJoCo (implicit damping, semi-implicit position) map of the slave on the spring-damper wall."""
    exp = experiment(architecture={"type": "pp", "b_m": 0.0, "k_m": 0.0, "b_s": 0.0, "k_s": 0.0},
                     channel={"delay": 3}, operator=PUSH,
                     environment={"type": "wall", "position": 0.05, "stiffness": 2000.0, "damping": 10.0})
    m, d, k, b, h = exp.slave.mass, exp.slave.damping, 2000.0, 10.0, DT
    den = m + h * d
    a = np.array([[1 - h * h * k / den, h * (m - h * b) / den], [-h * k / den, (m - h * b) / den]])
    expected = np.sort_complex(np.r_[np.linalg.eigvals(a), PlantDiscretization.mujoco(0.5, 5.0, DT).e])
    poles = contact_loop_poles(exp)
    poles = np.sort_complex(poles[np.abs(poles) > 1e-6])  # drop the delay line's poles at 0
    np.testing.assert_allclose(poles, expected, rtol=1e-9, atol=1e-9)


def _boundary_stiffness(delay: int) -> float:
    """Ke at which the PF loop's largest pole crosses the unit circle (bisection in log Ke)."""
    lo, hi = 100.0, 3000.0
    assert _radius("pf", delay, lo) < 1.0 < _radius("pf", delay, hi)
    for _ in range(8):  # 30^(1/256): within 1.4 %
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if _radius("pf", delay, mid) > 1.0 else (mid, hi)
    return math.sqrt(lo * hi)


@pytest.mark.parametrize("delay,expected", [(5, 600.6), (10, 405.7)])
def test_classes_on_either_side_of_the_analytic_pf_boundary(delay, expected):
    """Below the boundary stiffness the simulated run settles on the wall, above it the slave bounces
    for good (a limit cycle: the unilateral wall lets go); PP at the same points stays inside the circle
    and settles."""
    kb = _boundary_stiffness(delay)
    assert kb == pytest.approx(expected, rel=0.015)  # the boundary to 1e-9 (30 bisections), here coarser
    below, above = simulate(_pf_on_wall("pf", delay, 0.7 * kb)), simulate(_pf_on_wall("pf", delay, 1.4 * kb))
    assert below.stability == "settled", below.metrics["stability_reason"]
    assert below.signals["f_e"][-1] == pytest.approx(10.0, rel=1e-2)  # resting on the wall with the push
    assert above.stability == "oscillating" and not above.stable, above.metrics["stability_reason"]
    late = above.signals["t"] > 4.5
    assert np.min(above.signals["f_e"][late]) == 0.0 and np.max(above.signals["f_e"][late]) > 30.0  # bouncing
    for k in (0.7 * kb, 1.4 * kb):
        assert _radius("pp", delay, k) < 1.0
        pp = simulate(_pf_on_wall("pp", delay, k))
        assert pp.stability == "settled", pp.metrics["stability_reason"]


# ---------------------------------------------------------------------------------------------------------
# The cases of the issue (configs/map_soft_hand.yaml, Ke = 5000)


def _soft_hand(arch: str, delay: int, *extra: str):
    return simulate(config.load(CONFIGS / "map_soft_hand.yaml",
                                [f"architecture.type={arch}", f"channel.delay={delay}", "environment.stiffness=5000.0",
                                 *extra]))


def test_issue_four_channel_limit_cycle_is_not_stable():
    """Delay 350: the slave swings metres off the wall. It leaves the master's 2.5 m workspace (diverged);
    with the workspaces widened to the old 10 m bound it runs to the end and is classed oscillating."""
    r = _soft_hand("four_channel", 350)
    assert r.stability == "diverged" and not r.stable and not r.metrics["stable"]
    assert "master.workspace" in r.reason and abs(r.signals["x_m"][-1]) >= 2.5
    wide = _soft_hand("four_channel", 350, "master.workspace=[-10, 10]", "slave.workspace=[-10, 10]")
    s = wide.signals
    assert wide.reason == "completed" and wide.stability == "oscillating" and not wide.stable
    assert np.min(s["x_s"]) < -4.0 and np.max(s["f_e"]) > 1000.0  # the issue's -4.7 m and 1366 N
    assert wide.metrics["stability_reason"].startswith("sustained")


def test_issue_pf_bounces_and_pp_settles_at_delay_400():
    pf, pp = _soft_hand("pf", 400), _soft_hand("pp", 400)
    late = pf.signals["t"] >= 7.5
    assert pf.stability == "oscillating" and not pf.stable
    assert np.min(pf.signals["f_e"][late]) == 0.0 and np.max(pf.signals["f_e"][late]) > 50.0  # on and off the wall
    assert np.sqrt(np.mean(pf.signals["v_s"][late] ** 2)) > 1.0
    assert pp.stability == "settled" and pp.stable
    # settled on the wall: PP's static force ratio is the coupling stiffness ratio, f_e / f_h = k_s / k_m = 4
    s, arch = pp.signals, pp.experiment.architecture
    assert s["x_s"][-1] > 0.8 and s["f_e"][-1] == pytest.approx(arch.k_s / arch.k_m * s["f_h"][-1], rel=1e-3)


def test_forced_tracking_is_settled_not_oscillating():
    """The seed's 0.1 Hz sine keeps the devices moving at ~0.4 m/s RMS to the end: the deviation from the
    10 s-periodic response is what decays."""
    r = simulate(config.load(CONFIGS / "pp_contact_sine.yaml"))
    late = r.signals["t"] >= 15.0
    assert np.sqrt(np.mean(r.signals["v_s"][late] ** 2)) > 0.3
    assert r.stability == "settled" and "10 s-periodic" in r.metrics["stability_reason"]


# ---------------------------------------------------------------------------------------------------------
# The workspace bound


def test_leaving_the_workspace_stops_at_the_first_sample_outside():
    """A free master pushed by 10 N (PF, no local loop, no wall) reaches 0.5 m: the run stops there."""
    exp = experiment(architecture={"type": "pf"}, operator=PUSH, environment={"type": "none"},
                     master={"workspace": [-1.0, 0.5]}, sim={"duration": 5.0})
    r = simulate(exp)
    x = r.signals["x_m"]
    assert r.stability == "diverged" and not r.stable
    assert x[-1] >= 0.5 and np.all(x[:-1] < 0.5) and r.metrics["steps"] < exp.sim.steps
    assert "master.workspace" in r.reason and "(-1, 0.5)" in r.reason
    # M a + D v = F from rest: x(t) = (F/D) (t - (M/D)(1 - exp(-D t/M))), so the crossing time is known
    F, M, D = 10.0, exp.master.mass, exp.master.damping
    t = r.signals["t"]
    assert x[-1] == pytest.approx(F / D * (t[-1] - M / D * (1 - np.exp(-D * t[-1] / M))), rel=5e-3)
    tighter = simulate(exp.model_copy(update={"sim": exp.sim.model_copy(update={"bound": 0.25})}))
    assert "sim.bound" in tighter.reason and tighter.signals["x_m"][-1] >= 0.25


@pytest.mark.parametrize("value,message", [
    ("[0.5, 2.0]", "slave.workspace: must contain the start position 0 m"),
    ("[-1.0, .inf]", "slave.workspace: must be finite"),
    ("3.0", "slave.workspace"),
])
def test_a_bad_workspace_is_a_config_error(value, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        config.load(CONFIGS / "map_soft_hand.yaml", [f"slave.workspace={value}"])


# ---------------------------------------------------------------------------------------------------------
# The sweep table and the map: three classes, three colours


def _three_class_sweep(out):
    from teleop_mj.apps.sweep import run_sweep

    # PF pushed into a wall at 5 cm, 9 or 10 samples of delay: 200 N/m settles, 800 N/m bounces (the
    # boundary is ~406 N/m at 10 samples), 1e5 N/m drives the actuators past the 300 N force bound.
    overrides = ["environment.position=0.05", "sim.duration=4", "sim.force_bound=300",
                 "operator={type: force, profile: {type: constant, value: 10.0}}"]
    grid = ["channel.delay=9,10", "environment.stiffness=200.0,800.0,100000.0"]
    return run_sweep(CONFIGS / "pf_contact_sine.yaml", grid=grid, overrides=overrides, out=out, workers=1,
                     progress=False)


def test_sweep_table_and_map_carry_the_three_classes(tmp_path):
    import csv

    import matplotlib.image

    from teleop_mj.cli import main
    from teleop_mj.apps.sweep.stability_map import DIVERGED_COLOUR, OSCILLATING_COLOUR, map_data

    out = tmp_path / "s"
    summary = _three_class_sweep(out)
    assert (summary.unstable, summary.oscillating, summary.diverged) == (4, 2, 2)
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:7] == ["channel.delay", "environment.stiffness", "stable", "reason", "stability",
                           "stability_reason", "contact_force_rmse"]
    table = [dict(zip(rows[0], r)) for r in rows[1:]]
    assert [(r["stable"], r["stability"]) for r in table[:3]] == [("true", "settled"), ("false", "oscillating"),
                                                                   ("false", "diverged")]
    assert table[1]["reason"] == "completed" and table[1]["stability_reason"].startswith("sustained")
    assert table[2]["reason"].startswith("diverged") and "sim.force_bound" in table[2]["stability_reason"]

    (panel,) = map_data(out, x="channel.delay", y="environment.stiffness")
    assert panel.state.tolist() == [["settled"] * 2, ["oscillating"] * 2, ["diverged"] * 2]
    assert np.all(np.isfinite(panel.metric[0])) and np.all(np.isnan(panel.metric[1:]))
    png = tmp_path / "map.png"
    assert main(["map", str(out), "--x", "channel.delay", "--y", "environment.stiffness", "--out", str(png)]) == 0
    pixels = matplotlib.image.imread(png)[..., :3]
    for colour in (OSCILLATING_COLOUR, DIVERGED_COLOUR):
        rgb = np.array([int(colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
        assert np.mean(np.all(np.abs(pixels - rgb) < 0.02, axis=-1)) > 0.02, colour  # a real area of the figure


def test_a_table_from_before_the_classes_is_refused(tmp_path, capsys):
    from teleop_mj.cli import main
    from teleop_mj.errors import ConfigError
    from teleop_mj.apps.sweep.table import OUTCOME_COLUMNS

    out = tmp_path / "s"
    _three_class_sweep(out)
    import csv
    import io

    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    drop = [rows[0].index(c) for c in OUTCOME_COLUMNS[2:]]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([[c for j, c in enumerate(r) if j not in drop] for r in rows])
    (out / "results.csv").write_text(buf.getvalue())  # the same rows without the class columns
    assert main(["map", str(out), "--x", "channel.delay", "--y", "environment.stiffness"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "older teleop-mj" in err[0] and "no stability column" in err[0]
    with pytest.raises(ConfigError, match="older teleop-mj"):
        _three_class_sweep(out)


def test_contact_loop_poles_of_the_hand_equal_a_local_master_impedance():
    """Two forms of one loop: PP with the soft PID hand (kp 50, kd 2) against the general four-channel with
    that hand folded into its local master controller (b_m 16 + 2, k_m 10 + 50) and a pushing operator."""
    push = "operator={type: force, profile: {type: constant, value: 10.0}}"
    folded = ("architecture={type: four_channel, transparent: false, b_m: 18.0, k_m: 60.0, "
              "c1: {damping: 64.0, stiffness: 40.0}, c4: {damping: -16.0, stiffness: -10.0}}")
    for delay in (0, 7, 30):
        common = [f"channel.delay={delay}", "environment.stiffness=1000.0"]
        a = contact_loop_poles(config.load(CONFIGS / "map_soft_hand.yaml", ["architecture.type=pp", *common]))
        b = contact_loop_poles(config.load(CONFIGS / "map_soft_hand.yaml", [folded, push, *common]))
        assert len(a) == len(b) == 2 * delay + 6
        np.testing.assert_allclose(np.sort(np.abs(a)), np.sort(np.abs(b)), rtol=0, atol=1e-7)
        assert np.max(np.abs(a)) < 1.0
