"""Parameter sweeps: every combination of a grid of config values, run in parallel, one CSV row each.

``teleop-mj sweep CONFIG --grid KEY=V1,V2 --grid KEY=START:STOP:N`` (docs/sweeps.md). The modules:

- :mod:`~teleop_mj.apps.sweep.grid`: grid syntax, value types, the cartesian product, point identity.
- :mod:`~teleop_mj.apps.sweep.point`: one point (validate, simulate, optionally record), run in a worker.
- :mod:`~teleop_mj.apps.sweep.backends`: in-process, local process pool, Dask.
- :mod:`~teleop_mj.apps.sweep.lockstep`: batches of points run as the worlds of one MuJoCo model (the default
  engine).
- :mod:`~teleop_mj.apps.sweep.table`: ``results.csv``, appended, truncation-tolerant, sorted at the end.
- :mod:`~teleop_mj.apps.sweep.runner`: plan, resume, run.
- :mod:`~teleop_mj.apps.sweep.stability_map`: the stability / metric map figure.
"""
from __future__ import annotations

from teleop_mj.apps.sweep.backends import DaskBackend, LocalPool, Serial, default_workers, make_backend
from teleop_mj.apps.sweep.grid import Axis, Point, format_value, key_kind, parse_axis, parse_grid, point_key, points
from teleop_mj.apps.sweep.point import evaluate
from teleop_mj.apps.sweep.lockstep import batches, evaluate_batch
from teleop_mj.apps.sweep.runner import MANIFEST, RESULTS, Plan, SweepSummary, default_sweep_out, plan, run_sweep
from teleop_mj.apps.sweep.table import CONTRACT_METRICS, TIMING_COLUMNS, ResultsTable, parse_cell

__all__ = [
    "Axis",
    "Point",
    "format_value",
    "key_kind",
    "parse_axis",
    "parse_grid",
    "point_key",
    "points",
    "evaluate",
    "evaluate_batch",
    "batches",
    "Serial",
    "LocalPool",
    "DaskBackend",
    "default_workers",
    "make_backend",
    "ResultsTable",
    "parse_cell",
    "CONTRACT_METRICS",
    "TIMING_COLUMNS",
    "Plan",
    "SweepSummary",
    "plan",
    "run_sweep",
    "default_sweep_out",
    "RESULTS",
    "MANIFEST",
]
