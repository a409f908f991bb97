"""Stability maps: a sweep's ``results.csv`` drawn over two of its parameters.

One panel per value of ``by`` (default ``architecture.type``: one per architecture). Each cell is a point,
in one of three colours by its ``stability`` class (:func:`teleop_mj.core.metrics.classify_stability`): settled
points are coloured by the metric (logarithmic colour scale when the metric is positive and spans more
than two decades), oscillating points (motion that does not decay: a limit cycle) are orange, diverged points dark grey;
failed points (an error) are hatched, missing points are blank. A white line follows the border of the
settled region. Axes are the numeric parameter values (cells centred on them), so uneven grids
are drawn to scale. Needs matplotlib (``teleop-mj[plot]``); the figure is rendered with the Agg backend.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleop_mj.errors import InputError
from teleop_mj.apps.sweep.grid import format_value
from teleop_mj.apps.sweep.runner import MANIFEST, RESULTS
from teleop_mj.apps.sweep.table import OUTCOME_COLUMNS, TIMING_COLUMNS, parse_cell

__all__ = ["MapData", "read_results", "map_data", "draw_map", "SETTLED_COLOUR", "OSCILLATING_COLOUR",
           "DIVERGED_COLOUR"]

#: The three classes' colours (settled cells take the metric's colour scale when there is one).
SETTLED_COLOUR = "#9fd39f"
OSCILLATING_COLOUR = "#f08c28"
DIVERGED_COLOUR = "#3a3a3a"


@dataclass(frozen=True)
class MapData:
    """The cells of one panel. ``metric`` is (ny, nx) with NaN where not settled or missing; ``state`` is
    (ny, nx) of ``"settled"``, ``"oscillating"``, ``"diverged"``, ``"error"`` or ``""`` (missing)."""

    title: str
    x: np.ndarray
    y: np.ndarray
    metric: np.ndarray
    state: np.ndarray


def read_results(sweep_dir: Path) -> tuple[list[str], list[dict[str, Any]], dict]:
    """The parameter columns, the rows (cells parsed) and the manifest of a sweep directory.

    A truncated last line (a killed sweep) is dropped; any other malformed content is an input error.

    Raises:
        InputError: no ``results.csv``; a file that is not UTF-8 CSV text with a ``stable`` column and
            distinct column names; a malformed row before the last; no complete row; a ``sweep.json`` that
            is not a JSON object.
    """
    sweep_dir = Path(sweep_dir)
    file = sweep_dir / RESULTS
    if not file.is_file():
        raise InputError(f"{file}: no such file (run teleop-mj sweep first)")
    try:
        with open(file, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:  # random bytes, NUL characters
        raise InputError(f"{file}: not a sweep results table ({str(exc).splitlines()[0]})") from None
    except OSError as exc:
        raise InputError(f"{file}: cannot read ({exc.strerror or exc})") from None
    header = lines[0] if lines else None
    if header is None or "stable" not in header:
        raise InputError(f"{file}: not a sweep results table (no stable column)")
    if "stability" not in header:
        raise InputError(f"{file}: written by an older teleop-mj (no stability column: its stable column "
                         f"meant bounded); run the sweep again into another --out")
    if len(set(header)) != len(header) or not all(header):
        raise InputError(f"{file}: not a sweep results table (empty or repeated column names)")
    body = lines[1:]
    for number, cells in enumerate(body[:-1], start=2):
        if len(cells) != len(header):
            raise InputError(f"{file}: line {number} has {len(cells)} cells, the header {len(header)}")
    rows = [{h: parse_cell(c) for h, c in zip(header, cells)} for cells in body if len(cells) == len(header)]
    if not rows:
        raise InputError(f"{file}: no complete row (no point has finished yet)")
    params = header[: header.index(OUTCOME_COLUMNS[0])]
    manifest_file = sweep_dir / MANIFEST
    manifest: Any = {}
    if manifest_file.exists():
        try:
            manifest = json.loads(manifest_file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise InputError(f"{manifest_file}: not a sweep manifest ({str(exc).splitlines()[0]})") from None
        if not isinstance(manifest, dict):
            raise InputError(f"{manifest_file}: not a sweep manifest (not a JSON object)")
    return params, rows, manifest


def _numeric(key: str, values: list[Any]) -> np.ndarray:
    try:
        out = np.array(sorted({float(v) for v in values}), dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"--x/--y {key}: values are not numbers") from None
    if not np.all(np.isfinite(out)):
        bad = ", ".join(f"{v:g}" for v in out if not np.isfinite(v))
        raise InputError(f"--x/--y {key}: values are not finite numbers ({bad})")
    return out


def map_data(
    sweep_dir: Path,
    *,
    x: str,
    y: str,
    metric: str = "contact_force_rmse",
    by: str | None = "architecture.type",
    where: dict[str, Any] | None = None,
) -> list[MapData]:
    """Arrange a sweep's rows into panels over (x, y).

    Args:
        x, y: parameter columns for the horizontal and vertical axes.
        metric: column coloured in settled cells.
        by: a parameter column giving one panel per value; if it is not a parameter (e.g.
            ``architecture.type`` when one architecture was swept), a single panel titled from the base config.
        where: fixed values for the other parameters (``{"master.mass": 0.5}``); every other parameter must
            take a single value in the table, or be fixed here.

    Raises:
        InputError: a key is not a column, or a parameter varies and is not fixed.
    """
    params, rows, manifest = read_results(sweep_dir)
    where = dict(where or {})
    for key in (x, y):
        if key not in params:
            raise InputError(f"--x/--y {key}: not a swept parameter (one of: {', '.join(params)})")
    if x == y:
        raise InputError(f"--x/--y {x}: the two axes must differ")
    if rows and metric not in rows[0] or metric in params:
        known = [c for c in (rows[0] if rows else {}) if c not in params and c not in TIMING_COLUMNS + ("error",)]
        raise InputError(f"--metric {metric}: not a metric of this sweep (one of: {', '.join(known)})")
    for key, value in where.items():
        if key not in params:
            raise InputError(f"--where {key}: not a swept parameter (one of: {', '.join(params)})")
        rows = [r for r in rows if format_value(r[key]) == format_value(value)]
        if not rows:
            raise InputError(f"--where {key}={format_value(value)}: no row has this value")
    panel_key = by if by in params else None
    for key in params:
        if key in (x, y, panel_key) or key in where:
            continue
        values = {format_value(r[key]) for r in rows}
        if len(values) > 1:
            raise InputError(f"{key}: varies in this sweep ({', '.join(sorted(values))}); "
                             f"fix it with --where {key}=VALUE or use it as --by")
    xs = _numeric(x, [r[x] for r in rows])
    ys = _numeric(y, [r[y] for r in rows])
    if panel_key is None:
        base = manifest.get("base", {})
        arch = (base.get("architecture") if isinstance(base, dict) else None) or {}
        arch = arch.get("type", "") if isinstance(arch, dict) else arch
        groups = {str(arch or Path(sweep_dir).name): rows}
    else:
        groups = {}
        for r in rows:
            groups.setdefault(format_value(r[panel_key]), []).append(r)
    panels = []
    for title, group in groups.items():
        value = np.full((len(ys), len(xs)), np.nan)
        state = np.full((len(ys), len(xs)), "", dtype=object)
        for r in group:
            i, j = int(np.searchsorted(ys, float(r[y]))), int(np.searchsorted(xs, float(r[x])))
            if r.get("error"):
                state[i, j] = "error"
            elif r.get("stability") == "settled":
                state[i, j] = "settled"
                m = r.get(metric)
                value[i, j] = float(m) if isinstance(m, (int, float)) and not isinstance(m, bool) else np.nan
            else:
                state[i, j] = "oscillating" if r.get("stability") == "oscillating" else "diverged"
        panels.append(MapData(title=title, x=xs, y=ys, metric=value, state=state))
    return panels


def _edges(c: np.ndarray) -> np.ndarray:
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def draw_map(panels: list[MapData], path: Path, *, x: str, y: str, metric: str, dpi: int = 110,
             bounds: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None) -> Path:
    """Draw the panels side by side into a PNG at ``path`` (one shared colour scale).

    ``bounds``: optional analytic boundaries by panel title, ``(xs (nx,), ys (ny,), radius (ny, nx))``: the
    largest pole modulus of a linear model over (x, y), drawn as a dashed black line where it is 1.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.colors import ListedColormap, LogNorm, Normalize
        from matplotlib.patches import Patch
    except ImportError:
        raise InputError("map: needs matplotlib (pip install 'teleop-mj[plot]')") from None

    finite = np.concatenate([p.metric[np.isfinite(p.metric)] for p in panels])
    norm = None
    if finite.size and metric not in ("stable", "stability"):
        lo, hi = float(finite.min()), float(finite.max())
        if lo > 0 and hi / lo > 100:
            norm = LogNorm(lo, hi)
        else:
            norm = Normalize(lo, hi if hi > lo else lo + 1)
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 1.2, 3.8), squeeze=False, constrained_layout=True)
    mesh = None
    for ax, p in zip(axes[0], panels):
        xe, ye = _edges(p.x), _edges(p.y)
        if norm is not None:
            mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(p.metric), cmap="viridis", norm=norm)
        else:  # no metric to show: settled cells in a single colour
            ax.pcolormesh(xe, ye, np.ma.masked_where(p.state != "settled", np.ones(p.state.shape)),
                          cmap=ListedColormap([SETTLED_COLOUR]), vmin=0, vmax=1)
        for cls, colour in (("oscillating", OSCILLATING_COLOUR), ("diverged", DIVERGED_COLOUR)):
            cells = np.ma.masked_where(p.state != cls, np.ones(p.state.shape))
            ax.pcolormesh(xe, ye, cells, cmap=ListedColormap([colour]), vmin=0, vmax=1)
        err = np.ma.masked_where(p.state != "error", np.ones(p.state.shape))
        ax.pcolor(xe, ye, err, cmap=ListedColormap(["white"]), hatch="///", edgecolor="#c03030", vmin=0, vmax=1)
        settled = (p.state == "settled").astype(float)
        if 0 < settled.sum() < settled.size and min(settled.shape) > 1:
            ax.contour(p.x, p.y, settled, levels=[0.5], colors="white", linewidths=1.2)
        bound = (bounds or {}).get(p.title)
        if bound is not None and np.nanmin(bound[2]) < 1.0 < np.nanmax(bound[2]):
            ax.contour(bound[0], bound[1], bound[2], levels=[1.0], colors="black", linewidths=1.2,
                       linestyles="--")
        counts = {c: int((p.state == c).sum()) for c in ("settled", "oscillating", "diverged")}
        ax.set_title(f"{p.title}: {counts['settled']}/{p.state.size} settled, {counts['oscillating']} "
                     f"oscillating, {counts['diverged']} diverged", fontsize=9)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes[0].tolist(), label=f"{metric} (settled points)", shrink=0.9)
    handles = [Patch(color=OSCILLATING_COLOUR, label="oscillating (motion not decaying)"),
               Patch(color=DIVERGED_COLOUR, label="diverged (left the workspace or a bound)"),
               Patch(facecolor="white", edgecolor="#c03030", hatch="///", label="error")]
    if mesh is None:
        handles.insert(0, Patch(color=SETTLED_COLOUR, label="settled"))
    if bounds:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="black", linestyle="--", label="analytic bound (largest pole |z| = 1)"))
    fig.legend(handles=handles, loc="outside lower center", fontsize=8, frameon=False,
               ncol=len(handles) if n > 1 else 2)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
