"""The recording streamed during the run holds what the post-hoc recording does.

``teleop-mj run`` (:func:`teleop_mj.io.run_dir.run_and_write`) hands the recording's blocks to a
:class:`~teleop_mj.output.recording.RecordingWriter` through the loop's ``on_start`` / ``on_block`` hooks,
and its sender thread sends them while the engine (``nogil``) computes the next block. Checked here against
two independent forms on the same seeded experiment (a run is deterministic, so two Simulations of one
config give the same trace): the post-hoc run directory (:func:`teleop_mj.io.run_dir.write_outputs`, the
whole trace in one block) and the plain reference writer of ``tests/test_recording_fast.py``
(``rr.Scalars.columns`` per signal, the archetypes' own columns for the scene). Read back with Rerun's chunk
reader: every entity, component, row and value, the properties and the blueprint's views. Blocks are made
small here (and the flush block smaller still) so that a short run crosses many block, flush and
3D-frame boundaries.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core import engine
from teleop_mj.core.loop import Simulation
from teleop_mj.io import run_dir
from teleop_mj.output import recording, scene
from conftest import CONFIGS, experiment, rrd_verify
from test_recording_fast import _content, _reference_rrd, _views

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"

#: A two-layer PP run over a lossy, jittery line with noisy sensors: base signals, x_ref, the measured
#: signals, both sides' coupling signals, a derived one (E_flight, computed after the run) and the two
#: channel ages (drawn before it): every kind of series a run records.
SECTIONS = dict(architecture={"type": "two_layer_pp"}, sim={"duration": 0.75},
                channel={"delay": 5, "loss": 0.1, "jitter": {"type": "uniform", "max": 3}},
                sensors={"master": {"position_noise": 1e-4}, "slave": {"force_noise": 0.05}})


def _streamed(tmp: Path, exp, monkeypatch, *, block: int = 64, send_block: int = 200):
    """run_and_write with blocks of ``block`` samples and flushes every ``send_block``; returns
    (result, out dir, the hand-overs (k1, posted) the loop made)."""
    monkeypatch.setattr(recording, "RECORD_BLOCK", block)
    monkeypatch.setattr(recording, "SEND_BLOCK", send_block)
    calls = []
    hook = recording.RecordingWriter.__call__

    def spy(self, k0, k1, rows=None):
        hook(self, k0, k1, rows)
        calls.append((k1, self._posted))

    monkeypatch.setattr(recording.RecordingWriter, "__call__", spy)
    result, timing = run_dir.run_and_write(tmp / "streamed", Simulation(exp))
    monkeypatch.undo()
    return result, tmp / "streamed", calls, timing


@pytest.fixture(scope="module")
def streamed_and_posthoc(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    tmp = tmp_path_factory.mktemp("stream")
    exp = experiment(**SECTIONS)
    result, out, calls, timing = _streamed(tmp, exp, mp)
    post = Simulation(exp).run()  # the same run again, without hooks
    # the post-hoc forms of the streamed run's own result (its metrics hold its timing, us_per_step)
    run_dir.write_outputs(tmp / "posthoc", result)
    metrics = json.loads((tmp / "posthoc" / "metrics.json").read_text())
    ref = _reference_rrd(tmp / "ref.rrd", result.signals, config_yaml=config.to_yaml(exp), metrics=metrics,
                         name=exp.name, exp=exp)
    return result, post, out, tmp / "posthoc", ref, calls, timing


def test_the_engine_runs_without_the_gil():
    """What lets the sender thread and the SDK's writer work while the loop computes."""
    assert engine.run_block.targetoptions.get("nogil") is True


def test_the_loop_hands_over_every_block_during_the_run(streamed_and_posthoc):
    result, _, _, _, _, calls, _ = streamed_and_posthoc
    n = result.metrics["steps"]
    assert n == 750 and result.reason == "completed"
    handed = sorted({posted for _, posted in calls})
    assert handed == list(range(64, n + 1, 64))  # every 64 samples, while the loop ran (the rest: finish)
    assert calls[-1][0] == n


def test_the_run_is_the_same_run(streamed_and_posthoc):
    """The hooks do not change the simulation: both traces are bit-identical, every kind of series is there."""
    result, post, *_ = streamed_and_posthoc
    assert list(result.signals) == list(post.signals)
    for k, v in post.signals.items():
        np.testing.assert_array_equal(result.signals[k], v, err_msg=k)
    assert {"x_ref", "x_m_meas", "E_flight", "channel_ms_age", "channel_sm_age", "H_m", "H_s"} <= set(post.signals)


def test_the_streamed_recording_holds_what_the_posthoc_and_the_plain_writers_do(streamed_and_posthoc):
    result, _, out, posthoc, ref, _, _ = streamed_and_posthoc
    got = _content(out / "recording.rrd")
    for other in (posthoc / "recording.rrd", ref):
        want = _content(other)
        assert sorted(got) == sorted(want)  # every entity, static and temporal
        for key in want:
            assert got[key] == want[key], key  # every component, row and value
        assert _views(out / "recording.rrd") == _views(other)
    entities = {e for e, _ in got}
    assert {"/" + recording.entity_of(s) for s in result.signals if s != "t"} <= entities
    assert {"/scene/master", "/scene/slave", "/scene/master/f_h", "/config", "/metrics", "/__properties"} <= entities
    assert len(got[("/scene/slave", False)]["sim_time"]) == 38  # 0.75 s at 50 Hz: frames 0, 20, ..., 740
    assert rrd_verify(out / "recording.rrd").returncode == 0


def test_the_streamed_run_directory_files_are_the_run(streamed_and_posthoc):
    result, _, out, posthoc, _, _, timing = streamed_and_posthoc
    with np.load(out / "trace.npz") as trace, np.load(posthoc / "trace.npz") as other:
        assert trace.files == other.files == list(result.signals)
        for k in trace.files:
            np.testing.assert_array_equal(trace[k], other[k], err_msg=k)
    assert (out / "metrics.json").read_text() == (posthoc / "metrics.json").read_text()
    assert (out / "config.yaml").read_text() == config.to_yaml(result.experiment)
    assert sorted(p.name for p in out.iterdir()) == sorted(run_dir.RUN_FILES)
    assert timing["rrd_s"] > 0 and timing["files_s"] > 0


def test_a_run_that_diverges_writes_a_valid_complete_recording(tmp_path, monkeypatch):
    """fig03 with gamma = 1 leaves its bounds mid-run: the loop stops at a sample that is no block boundary;
    the streamed recording ends there, holds every series up to it and the metrics, equals the post-hoc one."""
    exp = config.load(FIG3, ["architecture.gamma=1.0", "sim.duration=3"])
    result, out, calls, _ = _streamed(tmp_path, exp, monkeypatch, block=64, send_block=100)
    n = result.metrics["steps"]
    assert result.reason.startswith("diverged") and 200 < n < exp.sim.steps and n % 64  # 296 samples
    assert calls[-1][0] == n  # the loop's last hand-over is where it stopped
    assert rrd_verify(out / "recording.rrd").returncode == 0
    from test_cli import _scalars

    logged = _scalars(out / "recording.rrd")
    for sig, values in result.signals.items():
        if sig != "t":
            np.testing.assert_array_equal(logged["/" + recording.entity_of(sig)], values, err_msg=sig)
    post = Simulation(exp).run()
    assert post.metrics["steps"] == n and post.reason == result.reason  # the same stop without the hooks
    run_dir.write_outputs(tmp_path / "posthoc", result)
    got, want = _content(out / "recording.rrd"), _content(tmp_path / "posthoc" / "recording.rrd")
    assert sorted(got) == sorted(want)
    for key in want:
        assert got[key] == want[key], key
    doc = json.loads(got[("/metrics", True)]["TextDocument:text"][0][0])
    assert doc["steps"] == n and doc["stable"] is False and doc["reason"] == result.reason


def test_a_run_that_raises_leaves_nothing_and_closes_the_recording(tmp_path, monkeypatch):
    """The loop fails mid-run (an interrupt in a hook): the writer is closed, no directory nor staging left."""
    monkeypatch.setattr(recording, "RECORD_BLOCK", 100)
    seen = []
    original = recording.RecordingWriter.close

    def close(self):
        seen.append(self)
        original(self)

    monkeypatch.setattr(recording.RecordingWriter, "close", close)
    sim = Simulation(experiment(sim={"duration": 0.5}))

    def stop(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "run", lambda **kw: (kw["on_start"]({"x_m": np.zeros(500)}), stop()))
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        run_dir.run_and_write(out, sim)
    assert seen and all(w._rec is None and not w._thread.is_alive() for w in seen)
    assert not out.exists() and not any(tmp_path.iterdir())


def test_the_scene_columns_are_what_the_archetypes_send():
    """The 3D frames' columns, built from their batches, against ``Transform3D.columns`` / ``Arrows3D.columns``."""
    import rerun as rr

    class Rec:
        def __init__(self):
            self.sent = {}

        def send_columns(self, path, *, indexes, columns):
            self.sent[path] = list(columns)

    exp = experiment(sim={"duration": 0.2})
    sc = scene.from_experiment(exp)
    rng = np.random.default_rng(2)
    signals = {s: rng.standard_normal(200) for s in ("x_m", "x_s", "f_h", "f_e")}
    idx = scene.display_indices(200, exp.sim.dt, 50.0)
    rec = Rec()
    assert recording._send_scene_frames(rec, sc, np.arange(200) * exp.sim.dt, signals, idx) == idx.size == 10
    for body in sc.bodies:
        if body.joint is None:
            continue
        kw = {"translation": body.positions(signals[body.joint][idx])}
        if tuple(body.quat) != (1.0, 0.0, 0.0, 0.0):
            kw["quaternion"] = np.repeat([recording._xyzw(body.quat)], idx.size, axis=0)
        force = scene.FORCES[body.joint]
        vectors = signals[force][idx, None] * recording.FORCE_SCALE * np.asarray(body.axis)[None, :]
        for path, want in ((f"scene/{body.name}", rr.Transform3D.columns(**kw)),
                           (f"scene/{body.name}/{force}", rr.Arrows3D.columns(vectors=vectors))):
            got = rec.sent[path]
            want = list(want)
            assert [c.component_descriptor() for c in got] == [c.component_descriptor() for c in want], path
            for g, w in zip(got, want):
                assert g.as_arrow_array().equals(w.as_arrow_array()), path


def test_a_disk_that_cannot_take_what_is_pending_stops_the_recording_before_the_sdk_meets_it(tmp_path, monkeypatch):
    """Rerun's file sink only logs a full disk, and a flush or disconnect asked of it afterwards can wait for
    ever: so before each send and flush the writer checks the room for what the SDK may still write. Too
    little: the recording's file is emptied (its blocks freed for the SDK's last writes) and ENOSPC raised;
    enough: nothing happens. The boundary is the pending bytes plus FULL_BELOW."""
    import errno

    path = tmp_path / "r.rrd"
    path.write_bytes(b"x" * 1000)

    class Vfs:
        def __init__(self, free):
            self.f_bavail, self.f_frsize = free, 1

    for free, raises in ((5000 + recording.FULL_BELOW, False), (4999 + recording.FULL_BELOW, True)):
        monkeypatch.setattr(recording.os, "statvfs", lambda p, free=free: Vfs(free))
        if raises:
            with pytest.raises(OSError) as err:
                recording._room(path, 5000)
            assert err.value.errno == errno.ENOSPC and path.stat().st_size == 0
        else:
            recording._room(path, 5000)
            assert path.stat().st_size == 1000
