"""The run directory, written in one place: ``recording.rrd``, ``trace.npz``, ``metrics.json`` and
``config.yaml`` (resolved) of one simulated experiment (docs/contract.md).

Two entries, one set of files:

* :func:`run_and_write` runs a :class:`~teleop_mj.core.loop.Simulation` and writes its directory, the
  recording streamed during the run (:class:`~teleop_mj.output.recording.RecordingWriter` on the loop's
  ``on_start`` / ``on_block`` hooks, so its encoding overlaps the loop): what ``teleop-mj run`` and
  ``teleop-mj bench`` do;
* :func:`write_outputs` writes the directory of a finished :class:`~teleop_mj.core.loop.Result` (the
  gallery's ``--runs`` directories), the recording from the whole trace.

Either way the directory is staged and appears whole or not at all (:func:`teleop_mj.io.outputs.staged`).
"""
from __future__ import annotations

import contextlib
import functools
import json
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

import numpy as np

from teleop_mj import config
from teleop_mj.config.task import articulated, axis_labels
from teleop_mj.io.outputs import staged

__all__ = ["RUN_FILES", "write_outputs", "run_and_write"]

#: What ``run`` writes (docs/contract.md).
RUN_FILES = ("recording.rrd", "trace.npz", "metrics.json", "config.yaml")


class _Files:
    """The resolved yaml (made once, by whichever thread asks first) and the trace files of one run."""

    def __init__(self, experiment, timing: dict) -> None:
        self.experiment, self.timing = experiment, timing
        self._yaml: str | None = None
        self._lock = threading.Lock()

    def yaml(self) -> str:
        with self._lock:
            if self._yaml is None:
                t0 = time.perf_counter()
                self._yaml = config.to_yaml(self.experiment)
                self.timing["yaml_s"] = time.perf_counter() - t0
            return self._yaml

    def write(self, tmp: Path, result, metrics: dict) -> None:
        """``trace.npz``, ``metrics.json``, ``config.yaml`` into ``tmp`` (``files_s``: their time, and the
        yaml's if it is made here)."""
        t0 = time.perf_counter()  # the yaml counts here only when it was not made during the run
        text = self.yaml()
        np.savez(tmp / "trace.npz", **result.signals)
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        (tmp / "config.yaml").write_text(text)
        self.timing["files_s"] = time.perf_counter() - t0


#: The interpreter's thread switch interval [s] while a recording streams: the engine returns from each
#: block (it runs without the GIL) needing the GIL back, which the recording's sender thread, busy in
#: Python, gives up only when the interval expires (5 ms by default: up to 5 ms lost per block).
SWITCH_INTERVAL = 0.0005


@contextlib.contextmanager
def _quick_gil_handover(on: bool) -> Iterator[None]:
    """:data:`SWITCH_INTERVAL` for the block (if ``on``), the previous interval restored after it."""
    before = sys.getswitchinterval()
    if on:
        sys.setswitchinterval(min(before, SWITCH_INTERVAL))
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def _trace_bytes(result) -> int:
    """About what ``trace.npz``, ``metrics.json`` and ``config.yaml`` take on disk [bytes]."""
    return sum(np.asarray(v).nbytes + 256 for v in result.signals.values()) + 64 * 1024


def _metrics(result) -> dict:
    metrics = dict(result.metrics)
    metrics["reason"] = result.reason
    return metrics


def _recording_args(exp, files: _Files, *, connect: str | None, live, model=None) -> dict:
    """The recording's arguments; ``model``: the run's compiled model (its scene is read from it, not
    compiled again; MuJoCo never writes a model while stepping, so a thread may read it meanwhile)."""
    from teleop_mj.output import recording, scene

    rate = exp.recording.scene_rate
    build = (functools.partial(scene.from_model, model) if model is not None
             else functools.partial(scene.from_experiment, exp))
    # MJCF devices: their articulated 3D scene is output/articulated.py's; the 1-DoF scene is not theirs
    return dict(name=exp.name, properties=recording.experiment_properties(exp), config_yaml=files.yaml,
                scene=build if rate > 0 and not articulated(exp) else None, scene_rate=rate or 50.0,
                connect=None if live is not None else connect or exp.recording.connect)


def _articulated_args(exp, result, model) -> dict:
    """MJCF devices: the recording's articulated scene of every body (:func:`teleop_mj.output.articulated.run_parts`,
    built from ``model``, the run's compiled model, or compiled again from the config when None) and the names of
    the (n, d) signals' columns (:func:`teleop_mj.output.axes.task_axes_of`)."""
    from teleop_mj.output import articulated as art, axes

    def parts():  # made while the SDK encodes the series
        from teleop_mj.core.task_space import build_model

        return art.run_parts(model if model is not None else build_model(exp), exp)

    return dict(parts=parts if exp.recording.scene_rate > 0 else None,
                axes=axes.task_axes_of(result.signals, axis_labels(exp)))


def _finish_live(live, result, files: _Files, metrics: dict, timing: dict) -> None:
    t0 = time.perf_counter()
    live.finish(result.signals, config_yaml=files.yaml(), metrics=metrics)
    timing["live_s"] = time.perf_counter() - t0


def write_outputs(out_dir: Path, result, *, rrd: bool = True, connect: str | None = None,
                  live=None, model=None) -> dict[str, float]:
    """Write the run's files into ``out_dir`` atomically; returns write timings [s] (``files_s``: the trace
    files and the resolved yaml; ``rrd_s``: the rest of the recording's wall time).

    The recording is written from the whole trace (:func:`~teleop_mj.output.recording.write_rrd`); the
    trace files are written while the SDK's writer thread still compresses it (its ``meanwhile``).

    Args:
        connect: send the whole recording to this viewer address at the end (when not streamed live).
        live: the :class:`~teleop_mj.output.recording.LiveStream` the run was streamed to; it is sent the rest
            of the recording (the signals the loop did not hold, config, metrics) and closed.
        model: MJCF devices: the run's compiled model of both devices (``Simulation.plant.model``), whose
            bodies the recording's articulated scene draws (:func:`teleop_mj.output.articulated.run_parts`);
            None: compiled again from the config (``core.task_space.build_model``, the same model).
    """
    exp = result.experiment
    timing: dict[str, float] = {}
    files = _Files(exp, timing)
    metrics = _metrics(result)
    try:
        with staged(out_dir, replaces=RUN_FILES) as tmp:
            if rrd and exp.recording.rerun:
                from teleop_mj.output import recording

                t0 = time.perf_counter()
                args = _recording_args(exp, files, connect=connect, live=live)
                if articulated(exp):
                    args.update(_articulated_args(exp, result, model))
                recording.write_rrd(tmp / "recording.rrd", result.signals, metrics=metrics,
                                    meanwhile=lambda: files.write(tmp, result, metrics), **args)
                timing["rrd_s"] = time.perf_counter() - t0 - timing.get("files_s", 0.0)
            else:
                files.write(tmp, result, metrics)
        if live is not None:
            _finish_live(live, result, files, metrics, timing)
    finally:
        if live is not None:
            live.close()
    return timing


def run_and_write(out_dir: Path, sim, *, rrd: bool = True, connect: str | None = None, live=None,
                  progress=None):
    """Run ``sim`` (a :class:`~teleop_mj.core.loop.Simulation`, not yet run) and write its directory into
    ``out_dir`` atomically, the recording streamed while the loop runs; returns ``(result, timing)``.

    The recording's series, 3D frames and static parts are handed to a
    :class:`~teleop_mj.output.recording.RecordingWriter` block by block (every
    :data:`~teleop_mj.output.recording.RECORD_BLOCK` samples, or the live stream's blocks), whose sender
    thread and the SDK's writer thread encode them while the engine (which runs without the GIL) computes
    the next block. After the loop: the derived signals, metrics, properties and blueprint, the trace files
    (while the SDK encodes the last block), one flush. A run that diverges writes the samples it has, as
    the post-hoc form does. ``timing``: ``files_s`` (trace files and yaml), ``rrd_s`` (the recording's wall
    time after the loop, but the files), ``live_s`` (the live stream's end).

    Args:
        connect: also send the recording to this viewer address (when not streamed live).
        live: a :class:`~teleop_mj.output.recording.LiveStream` to stream the run to (its blocks drive the
            loop's); it is finished and closed here.
        progress: the loop's :class:`~teleop_mj.core.progress.Progress` report, or None.

    Raises:
        OutputError: the disk filled while writing (nothing is left behind); whatever the run raised (the
        recording is closed and the directory not written).
    """
    exp = sim.experiment
    if articulated(exp):
        # MJCF devices: their (n, d) signals are recorded from the finished trace, one series per axis
        result = sim.run(progress=progress)
        return result, write_outputs(out_dir, result, rrd=rrd, connect=connect, live=live, model=sim.plant.model)
    timing: dict[str, float] = {}
    files = _Files(exp, timing)
    writer = None
    try:
        with staged(out_dir, replaces=RUN_FILES) as tmp:
            if rrd and exp.recording.rerun:
                from teleop_mj.output import recording

                writer = recording.RecordingWriter(tmp / "recording.rrd", dt=exp.sim.dt,
                                                   extra=sim.coupling.derived_signals,
                                                   **_recording_args(exp, files, connect=connect, live=live,
                                                                     model=sim.plant.model))
            hooks = [h for h in (writer, live) if h is not None]
            block = min(h.block_steps for h in hooks) if hooks else 0

            def on_block(k0: int, k1: int, rows: np.ndarray) -> None:
                for hook in hooks:
                    hook(k0, k1, rows)

            try:
                with _quick_gil_handover(writer is not None):
                    result = sim.run(on_start=writer.start if writer is not None else None,
                                     on_block=on_block if hooks else None, block_steps=block, progress=progress)
            except BaseException:
                if writer is not None:
                    writer.close()
                raise
            metrics = _metrics(result)
            if writer is not None:
                t0 = time.perf_counter()
                writer.finish(result.signals, metrics=metrics, meanwhile=lambda: files.write(tmp, result, metrics),
                              meanwhile_bytes=_trace_bytes(result))
                timing["rrd_s"] = time.perf_counter() - t0 - timing.get("files_s", 0.0)
            else:
                files.write(tmp, result, metrics)
        if live is not None:
            _finish_live(live, result, files, metrics, timing)
    finally:
        if writer is not None:
            writer.close()
        if live is not None:
            live.close()
    return result, timing
