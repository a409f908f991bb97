"""The recording's fast path holds what the plain one does.

``write_rrd`` builds the series' ``Scalars`` columns from shared offsets, sends the series first, builds the
3D scene after them, flushes only between blocks and once at the end, and lets the run directory write its
other files while the SDK still encodes (``meanwhile``). Checked here against a reference writer kept in
this file: the plain form (``rr.Scalars.columns`` per signal, everything sent, then one flush), whose
recording must hold the same entities, components, rows and values, the same properties and the same
blueprint views.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core.loop import simulate
from teleop_mj.io import run_dir
from teleop_mj.output import recording, scene
from conftest import experiment, rrd_verify


def _reference_rrd(path: Path, signals: dict, *, config_yaml: str, metrics: dict, name: str, exp) -> Path:
    """The plain writer: one ``rr.Scalars.columns`` per signal over the whole trace, then the documents,
    the scene and the blueprint, one flush."""
    import rerun as rr

    rec = recording.new_stream(name)
    rec.set_sinks(rr.FileSink(str(path)))
    recording.send_properties(rec, name=name, command="run", config=recording.experiment_properties(exp),
                              metrics=metrics)
    t = np.asarray(signals["t"], dtype=float)
    panels = set()
    for sig, values in signals.items():
        if sig == "t" or np.shape(values) != t.shape:
            continue
        panels.add(recording.panel_of(sig))
        rec.log(recording.entity_of(sig), recording._series_style(sig), static=True)
        rec.send_columns(recording.entity_of(sig), indexes=[rr.TimeColumn(recording.TIMELINE, duration=t)],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))
    recording._send_documents(rec, config_yaml, metrics)
    recording.send_scene(rec, scene.from_experiment(exp), signals, rate=exp.recording.scene_rate)
    rec.send_blueprint(recording.blueprint(panels, title=name, scene=True))
    rec.flush(timeout_sec=60)
    rec.disconnect()
    return path


_VOLATILE = ("start_time", "RowId", "rerun.controls")  # the SDK's clock and row ids differ between writes


def _content(rrd: Path) -> dict:
    """(entity, static) -> column -> its values in sim_time order, for the recording store."""
    import rerun.chunk as rc

    parts: dict = {}
    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        rb = chunk.to_record_batch()
        cols = {n: rb.column(n).to_pylist() for n in rb.schema.names if not any(v in n for v in _VOLATILE)}
        parts.setdefault((chunk.entity_path, chunk.is_static), []).append(cols)
    out = {}
    for key, chunks in parts.items():
        merged: dict[str, list] = {}
        for cols in chunks:
            for n, v in cols.items():
                merged.setdefault(n, []).extend(v)
        if "sim_time" in merged:
            order = np.argsort(np.asarray([x.total_seconds() if hasattr(x, "total_seconds") else x
                                           for x in merged["sim_time"]], dtype=float), kind="stable")
            merged = {n: [v[i] for i in order] for n, v in merged.items()}
        out[key] = merged
    return out


def _views(rrd: Path) -> list[tuple]:
    """The blueprint's views: sorted (class, origin, name)."""
    import rerun.chunk as rc

    reader = rc.RrdReader(str(rrd))
    views = []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            rb = chunk.to_record_batch()
            names = rb.schema.names
            if "ViewBlueprint:class_identifier" not in names:
                continue
            cls = [v[0] for v in rb.column("ViewBlueprint:class_identifier").to_pylist()]
            origin = [v[0] if v else None for v in rb.column("ViewBlueprint:space_origin").to_pylist()]
            title = [v[0] if v else None for v in rb.column("ViewBlueprint:display_name").to_pylist()]
            views += list(zip(cls, origin, title))
    return sorted(views)


def test_the_scalar_column_is_what_the_archetype_sends():
    """Same descriptor, same arrow data (a list array of one float64 per row), empty and one-row included."""
    import rerun as rr

    rng = np.random.default_rng(3)
    for n in (0, 1, 257):
        v = rng.standard_normal(n)
        (ref,) = list(rr.Scalars.columns(scalars=v))
        (got,) = recording._scalar_column(v, recording._unit_offsets(n))
        assert got.component_descriptor() == ref.component_descriptor()
        assert got.as_arrow_array().equals(ref.as_arrow_array()), n


@pytest.fixture(scope="module")
def run_and_reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fast")
    exp = experiment(architecture={"type": "two_layer_pp"}, channel={"delay": 5}, sim={"duration": 0.6})  # waves, energies: extra panels
    result = simulate(exp)
    run_dir.write_outputs(tmp / "run", result)
    metrics = json.loads((tmp / "run" / "metrics.json").read_text())
    ref = _reference_rrd(tmp / "ref.rrd", result.signals, config_yaml=config.to_yaml(exp), metrics=metrics,
                         name=exp.name, exp=exp)
    return result, tmp / "run", ref


def test_the_run_directory_recording_holds_what_the_plain_writer_does(run_and_reference):
    result, out, ref = run_and_reference
    got, want = _content(out / "recording.rrd"), _content(ref)
    assert sorted(got) == sorted(want)  # every entity, static and temporal
    for key in want:
        assert got[key] == want[key], key  # every component, row and value
    # the series are all there, the scene moves, the properties and documents are there
    entities = {e for e, _ in want}
    assert {"/" + recording.entity_of(s) for s in result.signals if s != "t"} <= entities
    assert {"/scene/master", "/scene/slave", "/config", "/metrics", "/__properties"} <= entities
    assert _views(out / "recording.rrd") == _views(ref) and len(_views(ref)) >= 7
    assert rrd_verify(out / "recording.rrd").returncode == 0


def test_the_run_directory_files_are_the_run(run_and_reference):
    result, out, _ = run_and_reference
    with np.load(out / "trace.npz") as trace:
        assert sorted(trace.files) == sorted(result.signals)
        for k, v in result.signals.items():
            np.testing.assert_array_equal(trace[k], v, err_msg=k)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["reason"] == result.reason and metrics["steps"] == result.metrics["steps"]
    assert (out / "config.yaml").read_text() == config.to_yaml(result.experiment)
    assert sorted(p.name for p in out.iterdir()) == sorted(run_dir.RUN_FILES)


class _Spy:
    """Counts the stream's flushes, and where ``meanwhile`` falls among them."""

    def __init__(self, monkeypatch):
        import rerun as rr

        self.events: list[str] = []
        flush = rr.RecordingStream.flush

        def spy(rec, *a, **k):
            self.events.append("flush")
            return flush(rec, *a, **k)

        monkeypatch.setattr(rr.RecordingStream, "flush", spy)


@pytest.mark.parametrize("n, block, mid_flushes", [(2500, 1000, 2), (1000, 1000, 0), (999, 1000, 0)])
def test_blocks_are_flushed_between_them_only_and_meanwhile_runs_before_the_last_flush(
        tmp_path, monkeypatch, n, block, mid_flushes):
    """A flush before each block after the first (the SDK holds one block at a time), none after the last
    (it is encoded while the rest is built), ``meanwhile`` once (while the writer's sender thread still
    sends, so the flushes between blocks may fall before or after it), then the one final flush; every
    sample read back."""
    from test_cli import _scalars

    monkeypatch.setattr(recording, "SEND_BLOCK", block)
    spy = _Spy(monkeypatch)
    signals = {"t": np.arange(n) * 1e-3, "x_m": np.random.default_rng(1).random(n), "f_e": np.cos(np.arange(n))}
    calls = []
    recording.write_rrd(tmp_path / "r.rrd", signals, config_yaml="a: 1", metrics={}, name="blocks",
                        meanwhile=lambda: (calls.append(len(spy.events)), spy.events.append("meanwhile")))
    assert spy.events.count("meanwhile") == 1 and len(calls) == 1
    assert spy.events.count("flush") == mid_flushes + 1 and spy.events[-1] == "flush"
    logged = _scalars(tmp_path / "r.rrd")
    for sig in ("x_m", "f_e"):
        np.testing.assert_array_equal(logged["/" + recording.entity_of(sig)], signals[sig], err_msg=sig)


def test_a_scene_given_as_a_callable_is_built_once_after_the_series(tmp_path, monkeypatch):
    exp = experiment(sim={"duration": 0.2})
    r = simulate(exp)
    spy = _Spy(monkeypatch)
    built = []

    def build():
        built.append(list(spy.events))
        return scene.from_experiment(exp)

    recording.write_rrd(tmp_path / "r.rrd", r.signals, config_yaml="a: 1", metrics={}, name="lazy", scene=build)
    assert built == [[]]  # once, before the final flush
    from test_scene import read_scene

    assert len(read_scene(tmp_path / "r.rrd")["/scene/slave"]["t"]) == 10  # 0.2 s at 50 Hz


def test_a_failure_in_meanwhile_propagates_and_the_run_directory_is_not_left(tmp_path, monkeypatch):
    """The trace files fail (a full disk) while the recording is being encoded: the error comes out, the
    recording is closed, and neither the run directory nor its staging is left."""
    r = simulate(experiment(sim={"duration": 0.2}))

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(run_dir.np, "savez", boom)
    out = tmp_path / "run"
    with pytest.raises(OSError, match="disk full"):
        run_dir.write_outputs(out, r)
    assert not out.exists() and not any(tmp_path.iterdir())
