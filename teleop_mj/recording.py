"""Rerun output, behind one module.

A finished trace is sent as columns (``send_columns``: ~1 µs per sample, against ~90 µs per ``log``
call), on the ``sim_time`` timeline (a duration). Styling (names, colours) is logged once as static, the
resolved config and the metrics are stored as static text documents, and a blueprint that lays out the
seed's plots (positions with the reference, velocities, forces, actuator forces, and, where the
architecture has them, waves and energies) is stored in the file.

Entity paths: ``plots/<panel>/<signal>``; the panel of a signal follows its name (:func:`panel_of`).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import numpy as np

__all__ = ["PANELS", "panel_of", "entity_of", "write_rrd", "blueprint"]

#: Panel id -> title, in display order.
PANELS = {
    "position": "Positions [m]",
    "velocity": "Velocities [m/s]",
    "force": "Forces f_h, f_e [N]",
    "actuator": "Actuator forces [N]",
    "acceleration": "Accelerations [m/s²]",
    "waves": "Wave variables [√W]",
    "energy": "Energies [J]",
    "other": "Other",
}

_COLOURS = {
    "x_m": (31, 119, 180), "v_m": (31, 119, 180), "f_h": (31, 119, 180), "tau_m": (31, 119, 180),
    "x_s": (255, 127, 14), "v_s": (255, 127, 14), "f_e": (255, 127, 14), "tau_s": (255, 127, 14),
    "x_ref": (60, 60, 60),
}


def panel_of(name: str) -> str:
    """The blueprint panel of a signal, from its name."""
    if name.startswith("x_"):
        return "position"
    if name.startswith("v_"):
        return "velocity"
    if name.startswith("a_"):
        return "acceleration"
    if name.startswith("tau"):
        return "actuator"
    if name.startswith("f_"):
        return "force"
    if name.startswith("wave_"):
        return "waves"
    if name.startswith(("E_", "H_", "energy")):
        return "energy"
    return "other"


def entity_of(name: str) -> str:
    return f"plots/{panel_of(name)}/{name}"


def blueprint(panels: Iterable[str], *, title: str = "teleop-mj"):
    """Time-series views for the given panels, with the config and metrics beside them."""
    import rerun.blueprint as rrb

    views = [rrb.TimeSeriesView(origin=f"plots/{p}", name=PANELS[p]) for p in PANELS if p in set(panels)]
    side = rrb.Vertical(
        rrb.TextDocumentView(origin="metrics", name="Metrics"),
        rrb.TextDocumentView(origin="config", name="Config"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Grid(*views, grid_columns=2 if len(views) > 3 else 1), side, column_shares=[3, 1]),
        rrb.TimePanel(state="collapsed"),
    )


def write_rrd(
    path: str | Path,
    signals: dict[str, np.ndarray],
    *,
    config_yaml: str,
    metrics: dict,
    name: str = "teleop-mj",
    connect: str | None = None,
) -> Path:
    """Write a recording of a finished trace to ``path`` (and stream it to ``connect`` if given).

    Args:
        signals: name -> (n,) array; must contain ``t`` [s].
        config_yaml: the resolved config, stored as a static text document at ``config``.
        metrics: stored as JSON at ``metrics``.
        connect: gRPC address of a running viewer (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
    """
    import rerun as rr

    path = Path(path)
    rec = rr.RecordingStream("teleop-mj", recording_id=name, send_properties=False)
    sinks = [rr.FileSink(str(path))]
    if connect:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks)
    t = np.asarray(signals["t"], dtype=float)
    times = [rr.TimeColumn("sim_time", duration=t)]
    panels = set()
    for sig, values in signals.items():
        if sig == "t":
            continue
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape:
            continue  # not a time series
        entity = entity_of(sig)
        panels.add(panel_of(sig))
        style = rr.SeriesLines(names=sig, colors=[_COLOURS[sig]] if sig in _COLOURS else None)
        rec.log(entity, style, static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))
    rec.log("config", rr.TextDocument(config_yaml, media_type=rr.MediaType.TEXT), static=True)
    rec.log(
        "metrics",
        rr.TextDocument(json.dumps(metrics, indent=2, default=str), media_type=rr.MediaType.TEXT),
        static=True,
    )
    rec.send_blueprint(blueprint(panels, title=name))
    rec.flush()
    rec.disconnect()
    return path
