"""operator.type: replay (docs/algorithms.md §8.1): a run's own f_h replays it bit for bit, the CSV path
equals the npz path, resampling against closed forms, and every bad recording is one ConfigError line
naming the key, raised when the config is loaded."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.config.recorded import read_recording, resample
from teleop_mj.core import operator
from teleop_mj.core.loop import simulate
from teleop_mj.errors import ConfigError
from teleop_mj.io.run_dir import write_outputs
from conftest import CONFIGS, ROOT, experiment

SHORT = {"duration": 2.0}
#: sensors with noise and quantisation, a jittery lossy channel, a seed: every seeded stream in play
NOISY = dict(
    sim={"duration": 2.0, "seed": 7},
    sensors={"master": {"position_noise": 1e-4, "force_noise": 0.05, "position_resolution": 1e-5,
                        "estimator": {"type": "kf"}},
             "slave": {"position_noise": 1e-4, "force_noise": 0.05}},
    channel={"delay": 4, "jitter": {"type": "uniform", "max": 3}, "loss": 0.1},
)


def _recorded(tmp_path, **sections):
    """A pid run of the seed's settings and its trace.npz written by the run directory's writer."""
    run = simulate(experiment(**sections))
    write_outputs(tmp_path / "run", run, rrd=False)
    return run, tmp_path / "run" / "trace.npz"


def _replay(path, signal="f_h", **sections):
    op = {"type": "replay", "file": str(path), "signal": signal}
    return experiment(operator=op, **sections)


@pytest.mark.parametrize("arch,sections", [("pf", {"sim": SHORT}), ("four_channel", NOISY),
                                           ("two_layer_pp", NOISY)], ids=["pf", "4ch-noise-jitter-loss",
                                                                          "two_layer-noise-jitter-loss"])
def test_replaying_a_runs_own_f_h_reproduces_it_bit_for_bit(tmp_path, arch, sections):
    sections = {**sections, "architecture": {"type": arch}}
    run, trace = _recorded(tmp_path, **sections)
    again = simulate(_replay(trace, **sections))
    # the open-loop replay tracks no reference: every other signal is there, bit for bit
    assert set(again.signals) == set(run.signals) - {"x_ref"}
    for name, values in again.signals.items():
        np.testing.assert_array_equal(values, run.signals[name], err_msg=name)
    assert again.stability == run.stability


def test_replaying_a_runs_x_ref_through_the_same_pid_reproduces_it_with_the_reference(tmp_path):
    sections = {**NOISY, "architecture": {"type": "pf"}}
    run, trace = _recorded(tmp_path, **sections)
    op = {"type": "replay", "file": str(trace), "signal": "x_ref", "kp": 400.0, "ki": 100.0, "kd": 40.0}
    again = simulate(experiment(operator=op, **sections))
    assert set(again.signals) == set(run.signals)
    for name, values in again.signals.items():
        np.testing.assert_array_equal(values, run.signals[name], err_msg=name)
    other = simulate(experiment(operator={**op, "kp": 300.0}, **sections))  # the gains do reach the law
    assert not np.array_equal(other.signals["x_m"], run.signals["x_m"])


def test_the_csv_path_equals_the_npz_path(tmp_path):
    run, trace = _recorded(tmp_path, sim=SHORT, architecture={"type": "pf"})
    csv = tmp_path / "f_h.csv"
    with open(csv, "w") as fh:  # repr: the shortest text that reads back to the same double
        fh.write("# f_h of a pid run\nt,x_m,f_h\n")
        for t, x, f in zip(run.signals["t"], run.signals["x_m"], run.signals["f_h"]):
            fh.write(f"{float(t)!r},{float(x)!r},{float(f)!r}\n")
    a, b = simulate(_replay(trace, sim=SHORT, architecture={"type": "pf"})), \
        simulate(_replay(csv, sim=SHORT, architecture={"type": "pf"}))
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
    np.testing.assert_array_equal(b.signals["f_h"], run.signals["f_h"])


def _sine_csv(path, *, rate: float, span: float, amplitude=3.0, frequency=2.0):
    t = np.arange(int(round(span * rate)) + 1) / rate
    x = amplitude * np.sin(2 * np.pi * frequency * t)
    with open(path, "w") as fh:
        fh.write("t,f_h\n")
        for a, b in zip(t, x):
            fh.write(f"{float(a)!r},{float(b)!r}\n")
    return t, x


def test_a_sine_recorded_at_another_rate_is_resampled_by_linear_interpolation(tmp_path):
    """A 2 Hz sine of 3 N recorded at 300 Hz, replayed at 1 kHz: between the file's samples t_i, t_i+1 the
    run's f_h(t_k) is x_i + (x_i+1 - x_i)(t_k - t_i)/(t_i+1 - t_i) (closed form, computed here sample by
    sample), within the interpolation bound A w^2 h^2 / 8 of the sine itself, and exact on shared times."""
    rate, a, f = 300.0, 3.0, 2.0
    t_f, x_f = _sine_csv(tmp_path / "sine.csv", rate=rate, span=1.1, amplitude=a, frequency=f)
    e = _replay(tmp_path / "sine.csv", sim={"duration": 1.0}, environment={"type": "none"})
    r = simulate(e)
    t = r.signals["t"]
    i = np.minimum(np.floor(t * rate + 1e-9).astype(int), len(t_f) - 2)
    closed = x_f[i] + (x_f[i + 1] - x_f[i]) * (t - t_f[i]) / (t_f[i + 1] - t_f[i])
    np.testing.assert_allclose(r.signals["f_h"], closed, rtol=0, atol=1e-12)
    bound = a * (2 * np.pi * f) ** 2 / (8 * rate ** 2)
    err = np.abs(r.signals["f_h"] - a * np.sin(2 * np.pi * f * t))
    assert err.max() <= bound * (1 + 1e-9) and err.max() > 0.5 * bound  # the bound is tight, not loose
    shared = np.isclose(t * rate, np.round(t * rate), rtol=0, atol=1e-9)  # every 10 ms
    np.testing.assert_allclose(r.signals["f_h"][shared], a * np.sin(2 * np.pi * f * t[shared]), rtol=0, atol=1e-12)


def test_the_runs_own_time_base_is_taken_as_it_is_not_interpolated():
    t = np.arange(50) * 1e-3
    x = np.random.default_rng(3).normal(size=50)
    out = resample(t, x, dt=1e-3, steps=40)
    assert out.flags.c_contiguous and np.array_equal(out, x[:40])
    # a time base one rounding step off the run's: interpolated, to the same values within rounding
    np.testing.assert_allclose(resample(t * (1 + 1e-15), x, dt=1e-3, steps=40), x[:40], rtol=0, atol=1e-9)


def test_a_relative_file_is_relative_to_the_config_that_names_it(tmp_path):
    (tmp_path / "data").mkdir()
    _sine_csv(tmp_path / "data" / "rec.csv", rate=1000.0, span=1.0)
    cfg = tmp_path / "replay.yaml"
    cfg.write_text("extends: %s\nsim: {duration: 1.0}\noperator: {type: replay, file: data/rec.csv}\n"
                   "architecture: pf\n" % (CONFIGS / "base" / "seed.yaml"))
    e = config.load(cfg)
    assert e.operator.file == str(tmp_path / "data" / "rec.csv")
    assert operator.create(e.operator, dt=e.sim.dt, steps=e.sim.steps).ref.shape == (1, 1000)


def test_the_shipped_replay_config_replays_its_100_hz_recording():
    e = config.load(CONFIGS / "replay_pf_contact.yaml")
    t, x = read_recording(e.operator.file, "f_h")
    assert t[0] == 0.0 and t[-1] == pytest.approx(10.0) and len(t) == 1001
    r = simulate(e)
    np.testing.assert_allclose(r.signals["f_h"][::10], x[:-1], rtol=0, atol=1e-12)  # the file's own samples
    assert r.signals["f_e"].max() > 0.0  # it pushes the slave onto the wall at 0.8 m as the recorded run did


# ---------------------------------------------------------------------------------------------------------
# Bad recordings: one ConfigError naming the key, at load time


def _write(path, text):
    path.write_text(text)
    return path


def _bad_cases(tmp):
    ok = "t,f_h\n" + "".join(f"{k / 100!r},{k}\n" for k in range(300))
    np.savez(tmp / "two.npz", t=np.arange(3000) * 1e-3, f_h=np.zeros((3000, 2)))
    np.savez(tmp / "short.npz", t=np.arange(500) * 1e-3, f_h=np.zeros(500))
    (tmp / "junk.npz").write_bytes(b"not a zip at all")
    return [
        ({"file": str(tmp / "missing.csv")}, "operator.file: ", "no such file"),
        ({"file": str(_write(tmp / "a.csv", ok)), "signal": "f_e"}, "operator.signal: ", "Input should be 'f_h' or 'x_ref'"),
        ({"file": str(_write(tmp / "b.csv", "t,f_e\n0,1\n3,1\n"))}, "operator.signal: ", "has no f_h (it has: f_e)"),
        ({"file": str(_write(tmp / "c.csv", "t,f_h\n0,1\n0.5,1\n0.4,1\n3,1\n"))}, "operator.file: ",
         "not strictly increasing at sample 2"),
        ({"file": str(_write(tmp / "d.csv", "t,f_h\n0,1\n1,nan\n3,1\n"))}, "operator.file: ", "not finite at sample 1"),
        ({"file": str(_write(tmp / "e.csv", "t,f_h[0],f_h[1]\n0,1,2\n3,1,2\n"))}, "operator.signal: ",
         "has 2 columns"),
        ({"file": str(tmp / "two.npz")}, "operator.signal: ", "shape (3000, 2)"),
        ({"file": str(tmp / "short.npz")}, "operator.file: ", "a run longer than its recording is refused"),
        ({"file": str(tmp / "junk.npz")}, "operator.file: ", "not a readable .npz"),
        ({"file": str(_write(tmp / "f.txt", ok))}, "operator.file: ", "must be a .npz trace or a .csv"),
        ({"file": str(_write(tmp / "g.csv", "t,f_h\n0,1\n1,x\n"))}, "operator.file: ", "line 3: not a number"),
        ({"file": str(_write(tmp / "h.csv", "f_h\n1\n2\n"))}, "operator.file: ", "no t column"),
        ({"file": str(tmp / "a.csv"), "kp": 10.0}, "operator.kp: ", "only with signal: x_ref"),
        ({}, "operator.file: ", "missing"),
    ]


def test_bad_recordings_are_one_config_error_naming_the_key(tmp_path):
    base = CONFIGS / "pf_contact_sine.yaml"
    for op, key, words in _bad_cases(tmp_path):
        with pytest.raises(ConfigError) as err:
            config.load(base, ["sim.duration=2.0", "operator=" + repr({"type": "replay", **op}).replace("'", '"')])
        msg = str(err.value)
        assert msg.startswith(key) and words in msg and "\n" not in msg, (op, msg)


def test_the_cli_refuses_a_bad_recording_with_exit_2_and_writes_nothing(tmp_path):
    bad = _write(tmp_path / "rec.csv", "t,f_h\n0,1\n1,2\n")  # 1 s of a 20 s run
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "run", str(CONFIGS / "pf_contact_sine.yaml"),
                        "--set", f"operator={{type: replay, file: {bad}}}", "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120,
                       env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "operator.file: the recording spans [0, 1] s" in lines[0]
    assert not out.exists()


def test_an_arm_runs_f_h_replays_it_only_on_a_master_that_carries_the_hand(tmp_path):
    """The premise of the bit-identical replay (docs/algorithms.md §8.1): the operator is only a force. The
    arm's f_h is its spring alone (its mass and damper are on the master in MuJoCo): on the bare master the
    replay is another run; on a master with the hand's mass and damping added it is the arm run, bit for bit."""
    arm = {"type": "arm", "mass": 0.2, "damping": 5.0, "reference": {"type": "constant", "value": 0.3}}
    sections = {"architecture": {"type": "pf"}, "sim": {"duration": 2.0},
                "environment": {"type": "wall", "position": 0.1, "stiffness": 800.0, "damping": 10.0}}
    run = simulate(experiment(operator=arm, **sections))
    write_outputs(tmp_path / "arm", run, rrd=False)
    bare = simulate(_replay(tmp_path / "arm" / "trace.npz", **sections))
    assert np.max(np.abs(bare.signals["x_m"] - run.signals["x_m"])) > 1e-2  # the hand's inertia is missing
    held = simulate(_replay(tmp_path / "arm" / "trace.npz", master={"mass": 0.5 + 0.2, "damping": 5.0 + 5.0},
                            **sections))
    for name in ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s"):
        np.testing.assert_array_equal(held.signals[name], run.signals[name], err_msg=name)


@pytest.mark.parametrize("signal", ["f_h", "x_ref"])
def test_the_stability_class_judges_the_input_the_run_used_not_the_file_read_again(tmp_path, signal):
    """The file is read once, when the run is built: the class at the end is judged on the recorded input as
    the run used it (its own f_h, or x_ref), so a file moved or rewritten meanwhile changes nothing (it was
    read a second time, up to MAX_RECORDING_BYTES, and a missing file failed the finished run)."""
    from teleop_mj.core.loop import Simulation

    run, trace = _recorded(tmp_path, sim=SHORT, architecture={"type": "pf"})
    op = {"type": "replay", "file": str(trace), "signal": signal}
    e = experiment(operator=op, sim=SHORT, architecture={"type": "pf"})
    present = simulate(e)
    sim = Simulation(e)
    trace.unlink()
    again = sim.run()
    assert again.metrics == {**present.metrics, "us_per_step": again.metrics["us_per_step"]}
