"""The Z-width study (docs/algorithms.md §8.3): the simulated map's classes against the analytic bound of the
sampled delayed loop (poles of arm + master + delayed coupling + slave + wall), and the command."""
from __future__ import annotations

import csv
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.analysis.hybrid import contact_loop_poles
from teleop_mj.apps.zwidth import analytic_radius, run_zwidth, zwidth_ranges
from teleop_mj.core.loop import simulate
from conftest import CONFIGS, ROOT, experiment

BASE = CONFIGS / "zwidth_arm.yaml"


def _on_wall(arch: str, delay: int, ke: float, be: float) -> config.Experiment:
    return config.load(BASE, [f"architecture.type={arch}", f"channel.delay={delay}",
                              f"environment.stiffness={ke!r}", f"environment.damping={be!r}"])


def _radius(arch: str, delay: int, ke: float, be: float) -> float:
    return float(np.max(np.abs(contact_loop_poles(_on_wall(arch, delay, ke, be)))))


def _boundary(delay: int, be: float) -> float:
    """Ke [N/m] where PF's largest pole crosses the unit circle, by bisection in log Ke (to 1e-6)."""
    lo, hi = 50.0, 2.0e4
    assert _radius("pf", delay, lo, be) < 1.0 < _radius("pf", delay, hi, be)
    while hi / lo > 1 + 1e-6:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if _radius("pf", delay, mid, be) > 1.0 else (mid, hi)
    return math.sqrt(lo * hi)


def test_the_arm_in_the_loop_is_a_proportional_hand_on_a_heavier_more_damped_master():
    """Two forms of one loop: the arm (m, B, K) against a PID hand kp = K (no ki, no kd) on a master with the
    arm's mass and damping added; the poles agree, and so do the simulated traces (to rounding: K (x0 - x)
    against K x0 - K x)."""
    arm = {"type": "arm", "mass": 0.2, "damping": 5.0, "stiffness": 300.0, "reference": {"type": "constant", "value": 0.3}}
    pid = {"type": "pid", "kp": 300.0, "ki": 0.0, "kd": 0.0, "reference": {"type": "constant", "value": 0.3}}
    env = {"type": "wall", "position": 0.1, "stiffness": 800.0, "damping": 10.0}
    for arch, delay in (("pf", 7), ("pp", 12), ("pf", 0)):  # (four_channel: its gains follow master.mass)
        a = experiment(architecture={"type": arch}, channel={"delay": delay}, operator=arm, environment=env,
                       sim={"duration": 3.0})
        b = experiment(architecture={"type": arch}, channel={"delay": delay}, operator=pid, environment=env,
                       sim={"duration": 3.0}, master={"mass": 0.7, "damping": 10.0})
        pa, pb = contact_loop_poles(a), contact_loop_poles(b)
        np.testing.assert_allclose(np.sort(np.abs(pa)), np.sort(np.abs(pb)), rtol=0, atol=1e-9)
        ra, rb = simulate(a), simulate(b)
        for name in ("x_m", "x_s", "f_h", "f_e", "tau_m"):
            np.testing.assert_allclose(ra.signals[name], rb.signals[name], rtol=1e-9, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("delay,be,expected", [(5, 10.0, 950.8), (10, 0.0, 385.7), (10, 30.0, 1029.7)])
def test_the_map_agrees_with_the_analytic_bound_away_from_it(tmp_path, delay, be, expected):
    """PF with the arm: the points 10 % inside the analytic Ke bound settle, 10 % outside they do not (a limit
    cycle: the unilateral wall lets go); PP's poles stay inside the circle at both and its points settle.
    The map is the zwidth command's sweep (lockstep engine)."""
    kb = _boundary(delay, be)
    assert kb == pytest.approx(expected, rel=2e-3)
    inside, outside = 0.9 * kb, 1.1 * kb
    assert _radius("pp", delay, inside, be) < 1.0 and _radius("pp", delay, outside, be) < 1.0
    z = run_zwidth(BASE, out=tmp_path / "zw", delays=[delay], stiffness=f"{inside!r},{outside!r}",
                   damping=f"{be!r}", architectures=["pf", "pp"], workers=1, progress=False, draw=False)
    assert z.summary.total == 4 and z.summary.errors == 0 and z.summary.engine == "lockstep"
    with open(tmp_path / "zw" / "results.csv") as fh:
        rows = {(r["architecture.type"], float(r["environment.stiffness"])): r["stability"] for r in csv.DictReader(fh)}
    assert rows[("pf", inside)] == "settled"
    assert rows[("pf", outside)] == "oscillating"
    assert rows[("pp", inside)] == rows[("pp", outside)] == "settled"
    assert zwidth_ranges(tmp_path / "zw")[("pf", delay, be)] == (inside, inside)


def test_the_command_writes_the_table_and_a_map_per_delay(tmp_path):
    out = tmp_path / "zw"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "teleop_mj.cli", "zwidth", str(BASE), "--delay", "5", "10", "--stiffness",
           "200:1400:3", "--damping", "0:20:2", "--architectures", "pf,pp", "--workers", "1", "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    assert p.returncode == 0, p.stderr
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 2 * 3
    for d in (5, 10):
        assert (out / f"zwidth_delay{d}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "pf, delay 10, Be 0 N s/m: settled Ke 200 .. 200 N/m" in p.stdout  # 385.7 N/m is the bound there
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    assert again.returncode == 0 and "0 run now, 24 already done" in again.stdout  # a sweep: resumable
    bad = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "zwidth", str(CONFIGS / "pf_contact_sine.yaml"),
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True, cwd=ROOT, timeout=120,
                         env=env)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "teleop-mj: error: operator.type: the Z-width study needs the arm operator (got pid)"]
    assert not (tmp_path / "bad").exists()


def test_the_maps_bound_line_is_the_bisected_bound():
    """The radius grid the map contours crosses 1 where the bisection finds the bound (to the grid's step)."""
    ke, be, radius = analytic_radius(BASE, "pf", 10, np.array([200.0, 2000.0]), np.array([0.0, 30.0]), points=80)
    assert radius.shape == (2, 80) and np.all(np.diff(np.log(ke)) > 0)
    step = ke[1] / ke[0]
    for row, expected in zip(radius, (_boundary(10, 0.0), _boundary(10, 30.0))):  # the bisection itself
        j = int(np.flatnonzero(row > 1.0)[0])  # the first unstable Ke of the row
        assert np.all(row[:j] < 1.0) and ke[j - 1] < expected <= ke[j] * (1 + 1e-9) and ke[j] / ke[j - 1] == pytest.approx(step)


@pytest.mark.parametrize("archs, delays, message", [
    (["pf", "no_such_arch"], [10], r"^architecture\.type: "),
    (["pf", "scattering_pf"], [0], r"^channel\.delay: scattering_pf needs a delay of at least"),
])
def test_a_bad_architecture_or_delay_is_refused_before_anything_runs(tmp_path, archs, delays, message):
    """Every (architecture, delay) of the study is a valid experiment, checked before the sweep starts:
    one ConfigError line naming the key, no output directory (not one error row per point)."""
    from teleop_mj.errors import ConfigError

    out = tmp_path / "zw"
    with pytest.raises(ConfigError, match=message) as info:
        run_zwidth(BASE, out=out, delays=delays, stiffness="200,400", damping="0", architectures=archs,
                   workers=1, progress=False, draw=False)
    assert "\n" not in str(info.value)
    assert not out.exists()


@pytest.mark.parametrize("delay,ke,be", [(10, 300.0, 0.0), (10, 800.0, 20.0), (5, 600.0, 10.0)])
def test_the_simulated_ringing_in_contact_is_the_dominant_pole(delay, ke, be):
    """An independent check of the bound's model: inside the boundary, once the slave stays on the wall,
    its velocity rings down as the loop's dominant pole p says, v_s(k) ~ |p|^k cos(arg(p) k). The decay per
    sample (a line fitted to the log of the positive peaks) and the ringing frequency (the peaks' spacing)
    of the MuJoCo run agree with contact_loop_poles to 2e-5 and 0.1 % (measured: 3e-6 and 0.02 %); the
    map's classes then flip where |p| crosses 1."""
    e = _on_wall("pf", delay, ke, be)
    p = contact_loop_poles(e)
    p = p[np.argmax(np.abs(p))]
    r = simulate(e)
    v, f = r.signals["v_s"], r.signals["f_e"]
    k0 = int(np.flatnonzero(f <= 0.0)[-1]) + 1  # from the last sample off the wall: the loop is linear after it
    assert k0 < 0.4 * len(v)
    s = v[k0:]
    peaks = np.array([j for j in range(1, len(s) - 1) if s[j] > s[j - 1] and s[j] >= s[j + 1] and s[j] > 0.0])
    assert len(peaks) >= 15
    decay = math.exp(np.polyfit(peaks, np.log(s[peaks]), 1)[0])
    assert decay == pytest.approx(abs(p), abs=2e-5)
    dt = e.sim.dt
    assert 1.0 / (np.mean(np.diff(peaks)) * dt) == pytest.approx(abs(np.angle(p)) / (2 * math.pi * dt), rel=1e-3)


@pytest.mark.parametrize("option, value, message", [
    ("stiffness", "1:2", r"^environment\.stiffness: Input should be a valid number \(got '1:2'\)"),  # not 62
    ("stiffness", "-100,200", r"^environment\.stiffness: "),
    ("damping", "0,abc", r"^environment\.damping: Input should be a valid number"),
])
def test_a_bad_wall_axis_is_refused_before_anything_runs(tmp_path, option, value, message):
    """A wall value that is no number (YAML 1.1 would read ``1:2`` as the base-60 number 62) or out of its
    range: one line naming the key, before the sweep runs (no results.csv with an error per point)."""
    from teleop_mj.errors import ConfigError

    out = tmp_path / "zw"
    axes = {"stiffness": "200,400", "damping": "0", option: value}
    with pytest.raises(ConfigError, match=message):
        run_zwidth(BASE, out=out, delays=[10], architectures=["pf"], workers=1, progress=False, draw=False, **axes)
    assert not out.exists()


def test_the_contact_loop_of_the_other_new_operators_is_their_pid_form(tmp_path):
    """Two forms of one loop: a replayed x_ref is tracked by the intention PID, and a live device in state
    mode pulls the master through K_c (x_dev - x_m) + B_c (v_dev - v_m), a PID with kp = K_c, kd = B_c,
    ki = 0 on an exogenous reference; their contact-loop poles are those of that PID (they were computed as
    for an open-loop force, Z_h = 0), while a replayed f_h and a live force are the open-loop force's."""
    env = {"type": "wall", "position": 0.1, "stiffness": 800.0, "damping": 10.0}
    common = {"architecture": {"type": "pf"}, "channel": {"delay": 7}, "environment": env}
    np.savez(tmp_path / "rec.npz", t=np.arange(30001) * 1e-3, x_ref=np.zeros(30001), f_h=np.zeros(30001))

    def poles(**sections):
        return np.sort_complex(contact_loop_poles(experiment(**common, **sections)))

    gains = {"kp": 300.0, "ki": 20.0, "kd": 4.0}
    pid = poles(operator={"type": "pid", **gains})
    replay = poles(operator={"type": "replay", "file": str(tmp_path / "rec.npz"), "signal": "x_ref", **gains})
    np.testing.assert_allclose(replay, pid, rtol=0, atol=1e-12)
    live = {"type": "udp", "mode": "state", "stiffness": 900.0, "damping": 6.0, "bind": "127.0.0.1:0"}
    coupled = poles(operator=live, sim={"realtime": True})
    np.testing.assert_allclose(coupled, poles(operator={"type": "pid", "kp": 900.0, "ki": 0.0, "kd": 6.0}),
                               rtol=0, atol=1e-12)
    force = poles(operator={"type": "force"})
    np.testing.assert_allclose(poles(operator={"type": "replay", "file": str(tmp_path / "rec.npz")}), force,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(poles(operator={"type": "udp", "bind": "127.0.0.1:0"}, sim={"realtime": True}),
                               force, rtol=0, atol=1e-12)
    assert len(pid) != len(force) or not np.allclose(pid, force)  # the two forms are not one by accident


def test_the_wave_master_bound_counts_a_live_couplings_damping():
    """scattering_pf's bound on the master's held damping (about 2 M/dt + D) counts every force held on the
    sampled v_m: the live coupling's B_c too, as it counts a PID's kd. b = 900 N s/m is under the bare
    master's 1005 N s/m but not with the coupling's 200 N s/m added."""
    arch = {"type": "scattering_pf", "b": 900.0}
    live = {"type": "udp", "mode": "state", "bind": "127.0.0.1:0"}
    experiment(architecture=arch, channel={"delay": 10}, operator={**live, "damping": 50.0}, sim={"realtime": True})
    from teleop_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^architecture\.b: b \+ operator\.damping = 1100 N s/m must be below 1005"):
        experiment(architecture=arch, channel={"delay": 10}, operator={**live, "damping": 200.0}, sim={"realtime": True})
