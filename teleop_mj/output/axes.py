"""Plots per axis of a multi-DoF trace, and the blueprint that lays them out.

A (T, d) signal is one entity, ``plots/<panel>/<name>`` (the entity a 1-DoF signal of that name has), with
d scalars per row, sent in one ``send_columns`` call per :data:`~teleop_mj.output.recording.SEND_BLOCK`
samples; its static ``SeriesLines`` names each instance ``<name>/<axis>`` (``x_m/x``, ``x_m/y``,
``x_m/z``) and colours it (x red, y green, z blue, as Rerun draws axes). Rerun 0.41's ``Scalars`` is a
batch per row and its time-series view draws each instance as a line of its own, so this multi-scalar
form needs no entity per axis: one call and one chunk per quantity instead of d, and the 1-DoF entity
names are unchanged. (T,) signals are not touched here: :mod:`teleop_mj.output.recording` sends them as
before, under the same names.

Axis names: the task's (``master.task``: a subset of x, y, z) for the task-space signals, the joints' for
the joint-space ones (``q_m``, ``q_s``, ``tau_m``, ``tau_s``: ``j0``, ``j1``, ... unless named); the run
command passes them in ``axes``.

The blueprint (:func:`blueprint`) keeps the 1-DoF panels for the (T,) signals and adds one time-series
view per (T, d) quantity, titled ``<name> [<unit>]``, holding its d axes, next to the 3D scene.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from teleop_mj.core.signals import SIGNALS, panel_of

__all__ = ["JOINT_SIGNALS", "AXIS_COLOURS", "vector_signals", "axis_names", "task_axes_of", "send_axes", "blueprint"]

#: The signals in joint space, shaped (T, n_joints); every other (T, d) signal is in the task space.
JOINT_SIGNALS = ("q_m", "q_s", "tau_m", "tau_s")

#: Line colour of the task axes x, y, z (Rerun's own axis colours); joint axes use :data:`_JOINT_COLOURS`.
AXIS_COLOURS = {"x": (230, 60, 50), "y": (60, 170, 60), "z": (50, 100, 230)}
_JOINT_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                  (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def vector_signals(signals: dict[str, np.ndarray]) -> dict[str, int]:
    """The (T, d) signals of a trace (T = ``len(t)``), name -> d, in the trace's order."""
    n = np.shape(signals["t"])[0]
    return {k: int(np.shape(v)[1]) for k, v in signals.items()
            if k != "t" and np.ndim(v) == 2 and np.shape(v)[0] == n and np.shape(v)[1] > 0}


def axis_names(name: str, d: int, axes: dict[str, Iterable[str]] | None = None) -> tuple[str, ...]:
    """The d axis names of signal ``name``: ``axes[name]`` if given, else ``j0..`` for a joint signal, else
    x, y, z (d <= 3) or ``0..d-1``.

    Raises:
        ValueError: ``axes[name]`` does not have d distinct names.
    """
    if axes and name in axes:
        out = tuple(str(a) for a in axes[name])
        if len(out) != d or len(set(out)) != d:
            raise ValueError(f"axes[{name!r}] = {list(out)}: expected {d} distinct names")
        return out
    if name in JOINT_SIGNALS:
        return tuple(f"j{i}" for i in range(d))
    return ("x", "y", "z")[:d] if d <= 3 else tuple(str(i) for i in range(d))


def task_axes_of(signals: dict[str, np.ndarray], labels: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """The ``axes`` of :func:`send_axes` for a run: the task axes' ``labels`` (``config.task.axis_labels``:
    x, y, z or q0, q1, ...) for every (T, d) signal with d = len(labels) that is not a joint signal
    (:data:`JOINT_SIGNALS` keep ``j0``, ``j1``, ...)."""
    labels = tuple(labels)
    return {name: labels for name, d in vector_signals(signals).items()
            if name not in JOINT_SIGNALS and d == len(labels)}


def _colours(names: tuple[str, ...]) -> list[tuple[int, int, int]]:
    if all(a in AXIS_COLOURS for a in names):
        return [AXIS_COLOURS[a] for a in names]
    return [_JOINT_COLOURS[i % len(_JOINT_COLOURS)] for i in range(len(names))]


def send_axes(rec, signals: dict[str, np.ndarray], *, axes: dict[str, Iterable[str]] | None = None
              ) -> dict[str, tuple[str, ...]]:
    """Send every (T, d) signal of the trace as one multi-scalar series (see the module docstring).

    Args:
        rec: a Rerun recording stream.
        signals: name -> array; ``t`` (T,) [s]; the (T, d) entries are sent, the others left alone.
        axes: axis names per signal (:func:`axis_names`).

    Returns:
        name -> its axis names, for :func:`blueprint`.
    """
    import rerun as rr

    from teleop_mj.output.recording import FLUSH_TIMEOUT, SEND_BLOCK, TIMELINE, entity_of

    t = np.asarray(signals["t"], dtype=float)
    sent = {}
    series = []
    for name, d in vector_signals(signals).items():
        names = axis_names(name, d, axes)
        sent[name] = names
        series.append((name, np.ascontiguousarray(signals[name], dtype=float), d))
    for name, _, _ in series:
        rec.log(entity_of(name), rr.SeriesLines(names=[f"{name}/{a}" for a in sent[name]],
                                                colors=_colours(sent[name])), static=True)
    for k0 in range(0, t.size, SEND_BLOCK):
        if k0:  # as recording's series: the SDK holds about one block at a time
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
        k1 = min(k0 + SEND_BLOCK, t.size)
        times = [rr.TimeColumn(TIMELINE, duration=t[k0:k1])]
        for name, values, d in series:
            # d scalars per row: the flat block with offsets 0, d, 2d, ... (what Scalars.columns(...)
            # .partition([d] * n) sends, without its per-row lengths list)
            offsets = np.arange(k1 - k0 + 1, dtype=np.int32) * d
            column = rr.ComponentColumn(rr.Scalars.descriptor_scalars(),
                                        rr.components.ScalarBatch(values[k0:k1].ravel()), offsets=offsets)
            rec.send_columns(entity_of(name), indexes=times, columns=[column])
    return sent


def _order(name: str) -> tuple[int, str]:
    keys = list(SIGNALS)
    return (keys.index(name) if name in SIGNALS else len(keys), name)


def blueprint(panels: Iterable[str], vectors: dict[str, tuple[str, ...]], *, title: str = "teleop-mj",
              scene: bool = False, eye: tuple[tuple[float, ...], tuple[float, ...]] | None = None):
    """Time-series views: a panel per 1-D panel (as the 1-DoF blueprint), and one per (T, d) quantity with
    its axes; the 3D scene (if ``scene``), config and metrics beside them.

    Args:
        panels: panels of the (T,) signals (what ``recording``'s series sender returns).
        vectors: the (T, d) signals and their axis names (what :func:`send_axes` returns).
        eye: (camera position, look target) [m] of the 3D view (:func:`teleop_mj.output.articulated.eye`).
    """
    import rerun.blueprint as rrb

    from teleop_mj.output.recording import PANELS, layout

    panels = set(panels)
    by_panel: dict[str, list[str]] = {}
    for name in sorted(vectors, key=_order):
        by_panel.setdefault(panel_of(name), []).append(name)
    views = []
    for p in PANELS:
        own = by_panel.get(p, [])
        if p in panels:  # the (T,) signals of the panel, without the quantities that have their own view
            views.append(rrb.TimeSeriesView(origin=f"plots/{p}", name=PANELS[p],
                                            contents=["+ $origin/**"] + [f"- $origin/{n}" for n in own]))
        for name in own:
            unit = SIGNALS[name].unit if name in SIGNALS else ""
            views.append(rrb.TimeSeriesView(origin=f"plots/{p}/{name}", name=f"{name} [{unit}]" if unit else name))
    return layout(views, scene=scene, eye=eye)
