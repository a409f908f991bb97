"""One sweep point, run where a worker is: base config + the point's overrides -> validate -> simulate.

:func:`evaluate` never raises for a problem of the point itself: an invalid value (ConfigError) or any
exception in the simulation becomes the outcome's ``error`` (one line), so the sweep goes on. It is a
module-level function of plain arguments, so process pools and Dask can ship it by reference; the worker
imports the package on the first call and reuses it for every later point.
"""
from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

from teleop_mj.errors import ConfigError
from teleop_mj.apps.sweep.grid import Point, format_value

__all__ = ["evaluate", "recording_name", "warm"]


def warm() -> None:
    """Import everything a point needs (a worker initializer: start-up paid once per worker)."""
    import teleop_mj.core.loop  # noqa: F401
    import teleop_mj.core.worlds  # noqa: F401  (the lockstep engine's)


def recording_name(point: Point) -> str:
    """A file name for the point's recording, e.g. ``channel.delay=10__environment.stiffness=200.0.rrd``."""
    text = "__".join(f"{k}={format_value(v)}" for k, v in point)
    return re.sub(r"[^\w.=+-]", "_", text) + ".rrd"


def evaluate(base: dict, point: Point, *, name: str, rrd_dir: str | None = None,
             fixed: Point = ()) -> dict[str, Any]:
    """Run one point.

    Args:
        base: the resolved base config mapping (``--set`` applied).
        point: ``((key, value), ...)``, applied like ``--set``.
        fixed: the sweep's ``--set`` overrides, applied again with the point's (they are already in
            ``base``): a point that swaps a section's ``type`` gets the new type's defaults plus what
            ``--set`` and the point set inside it, as one command would (:func:`teleop_mj.config.swaps_type`).
        name: experiment name (the config's stem).
        rrd_dir: if given, write the point's Rerun recording into this directory.

    Returns:
        ``point``, ``stable`` (bool or None on error), ``reason``, ``metrics`` (name -> value, empty on
        error), ``wall_s`` (config + simulation + recording [s]) and ``error`` ("" when it ran).
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"point": point, "stable": None, "reason": "", "metrics": {}, "error": ""}
    try:
        from teleop_mj import config
        from teleop_mj.core.loop import simulate

        data = config.apply_overrides(base, [*fixed, *point])
        experiment = config.load_dict(data, name=name)
        result = simulate(experiment)
        out.update(stable=result.stable, reason=result.reason, metrics=dict(result.metrics))
        if rrd_dir is not None:
            from teleop_mj.output.recording import experiment_properties, write_rrd

            props = {**experiment_properties(experiment), **{str(k): v for k, v in point}}  # the point's values
            write_rrd(Path(rrd_dir) / recording_name(point), result.signals, config_yaml=config.to_yaml(experiment),
                      metrics=result.metrics, name=experiment.name, command="sweep", properties=props)
    except ConfigError as exc:
        out["error"] = str(exc)
    except Exception as exc:  # noqa: BLE001 - a failing point is a result, the sweep goes on
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out
