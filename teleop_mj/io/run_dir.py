"""The run directory, written in one place: ``recording.rrd``, ``trace.npz``, ``metrics.json`` and
``config.yaml`` (resolved) of one simulated experiment (docs/contract.md).

Used by ``teleop-mj run`` (:mod:`teleop_mj.cli.commands.run`), the gallery's ``--runs`` directories
(:mod:`teleop_mj.apps.gallery`) and ``teleop-mj bench``, so every run directory has the same files and JSON.
"""
from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np

from teleop_mj import config
from teleop_mj.config.task import articulated, axis_labels
from teleop_mj.io.outputs import staged

__all__ = ["RUN_FILES", "write_outputs"]

#: What ``run`` writes (docs/contract.md).
RUN_FILES = ("recording.rrd", "trace.npz", "metrics.json", "config.yaml")


def write_outputs(out_dir: Path, result, *, rrd: bool = True, connect: str | None = None,
                  live=None, model=None) -> dict[str, float]:
    """Write the run's files into ``out_dir`` atomically; returns write timings [s] (``files_s``: the trace
    files and the resolved yaml; ``rrd_s``: the rest of the recording's wall time).

    The recording's series are handed to Rerun first; the yaml, the 3D scene and the trace files are made
    while the SDK's writer thread still compresses them (:func:`~teleop_mj.output.recording.write_rrd`'s
    ``meanwhile``), which is what bounds the time of a run directory.

    Args:
        connect: send the whole recording to this viewer address at the end (when not streamed live).
        live: the :class:`~teleop_mj.output.recording.LiveStream` the run was streamed to; it is sent the rest
            of the recording (the signals the loop did not hold, config, metrics) and closed.
        model: MJCF devices: the run's compiled model of both devices (``Simulation.plant.model``), whose
            bodies the recording's articulated scene draws (:func:`teleop_mj.output.articulated.run_parts`);
            None: compiled again from the config (``core.task_space.build_model``, the same model).
    """
    exp = result.experiment
    timing = {}
    metrics = dict(result.metrics)
    metrics["reason"] = result.reason
    yaml_text: list[str] = []

    def resolved_yaml() -> str:  # config.yaml and the recording's config document; made once, when first needed
        if not yaml_text:
            t0 = time.perf_counter()
            yaml_text.append(config.to_yaml(exp))
            timing["yaml_s"] = time.perf_counter() - t0
        return yaml_text[0]

    try:
        with staged(out_dir, replaces=RUN_FILES) as tmp:
            def write_files() -> None:
                text = resolved_yaml()
                t0 = time.perf_counter()
                np.savez(tmp / "trace.npz", **result.signals)
                (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
                (tmp / "config.yaml").write_text(text)
                timing["files_s"] = timing["yaml_s"] + time.perf_counter() - t0

            if rrd and exp.recording.rerun:
                from teleop_mj.output import articulated as art, axes, recording, scene

                t0 = time.perf_counter()
                rate = exp.recording.scene_rate
                mjcf = articulated(exp)

                def parts():  # made while the SDK encodes the series
                    from teleop_mj.core.task_space import build_model

                    return art.run_parts(model if model is not None else build_model(exp), exp)

                # the yaml, the scene and the trace files are made while the SDK's writer thread encodes the
                # series (write_rrd calls them after sending the series)
                recording.write_rrd(
                    tmp / "recording.rrd", result.signals, config_yaml=resolved_yaml, metrics=metrics, name=exp.name,
                    connect=None if live is not None else connect or exp.recording.connect,
                    # MJCF devices: the articulated scene of every body (output/articulated.py), not the 1-DoF one
                    scene=functools.partial(scene.from_experiment, exp) if rate > 0 and not mjcf else None,
                    parts=parts if rate > 0 and mjcf else None,
                    scene_rate=rate or 50.0, properties=recording.experiment_properties(exp), meanwhile=write_files,
                    axes=axes.task_axes_of(result.signals, axis_labels(exp)) if mjcf else None)
                timing["rrd_s"] = time.perf_counter() - t0 - timing.get("files_s", 0.0)
            else:
                write_files()
        if live is not None:
            t0 = time.perf_counter()
            live.finish(result.signals, config_yaml=resolved_yaml(), metrics=metrics)
            timing["live_s"] = time.perf_counter() - t0
    finally:
        if live is not None:
            live.close()
    return timing
