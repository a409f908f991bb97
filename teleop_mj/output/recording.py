"""Rerun output, behind one module.

A finished trace is sent as columns (``send_columns``: ~1 µs per sample, against ~90 µs per ``log``
call), on the ``sim_time`` timeline (a duration). Styling (names, colours) is logged once as static, the
resolved config and the metrics are stored as static text documents, and a blueprint that lays out the
seed's plots (positions with the reference, velocities, forces, actuator forces, and, where the
architecture has them, waves and energies) is stored in the file.

Entity paths: ``plots/<panel>/<signal>``; the panel of a signal is its row in
the signal table (:mod:`teleop_mj.core.signals`, :func:`panel_of`).

Every recording the project writes (``run``, its live stream, ``estimate``, ``bench``, ``sweep --rrd``,
``gallery --runs``) has the application id :data:`APPLICATION_ID` and its times on the one timeline
:data:`TIMELINE`, and carries recording properties (:func:`send_properties`: the viewer's recording panel
and a catalog's columns): its name, ``config`` (the config's name, the command, the architecture, ...) and
``metrics`` (each scalar metric).

3D scene (:mod:`teleop_mj.output.scene`): the MuJoCo geometry of every body is logged once, static, at
``scene/<body>/<geom>`` (boxes, capsules, ... from ``model.geom_*``); the moving bodies get a temporal
``Transform3D`` at ``scene/<body>`` (``scene/master``, ``scene/slave``; the wall's is static) at the
display rate ``recording.scene_rate`` [Hz] (default 50, not every physics step), sent as columns from
the finished trace, with the forces ``f_h`` and ``f_e`` as arrows (``scene/master/f_h``,
``scene/slave/f_e``, :data:`FORCE_SCALE` m per N). A ``Spatial3DView`` of ``scene`` sits next to the plots.

MJCF devices (issue 16): each (T, d) signal is one multi-scalar entity (:mod:`teleop_mj.output.axes`) and the
3D scene is the articulated one (:mod:`teleop_mj.output.articulated`: every body of both devices), passed to
:func:`write_rrd` as ``axes`` and ``parts``; the blueprint is then :func:`teleop_mj.output.axes.blueprint`.

Live streaming (:class:`LiveStream`): during a run, blocks of samples (``recording.stream_block`` [s] of
simulated time each) are handed over by the loop's ``on_block`` hook and sent to a viewer by a sender
thread (base signals and the 3D scene; ``x_ref`` whole at the start); the signals the loop does not hold
(the coupling's waves and energies, the sensor estimates), the metrics and the config follow when the
run ends.
"""
from __future__ import annotations

import functools
import json
import numbers
import os
import socket
import sys
import urllib.parse
import uuid
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from teleop_mj.errors import InputError
from teleop_mj.core.signals import BASE_SIGNALS, panel_of  # noqa: F401  (panel_of: the recorder's panels)
from teleop_mj.output.scene import FORCES as _FORCES

__all__ = ["APPLICATION_ID", "TIMELINE", "PANELS", "FORCE_SCALE", "panel_of", "entity_of", "write_rrd",
           "blueprint", "send_scene", "send_properties", "experiment_properties", "new_stream",
           "normalise_address", "has_display", "LiveStream"]

#: The application id of every recording (the viewer groups recordings by it).
APPLICATION_ID = "teleop-mj"

#: The one timeline [s, as a duration]: simulated time for a run, the log's time for ``estimate``.
TIMELINE = "sim_time"

#: Length of the force arrows in the 3D scene per newton [m/N] (30 N -> 0.15 m).
FORCE_SCALE = 0.005

#: Panel id -> title, in display order (the panels of :data:`teleop_mj.core.signals.PANELS`).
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


def _recording_id(name: str) -> str:
    """A unique id per run (the viewer merges recordings that share one), readable by its experiment."""
    return f"{'_'.join(name.split())}-{uuid.uuid4().hex[:12]}"


def new_stream(name: str):
    """A recording stream of the application :data:`APPLICATION_ID` with a unique id readable by ``name``;
    the SDK's own properties (the start time) are sent with it."""
    import rerun as rr

    return rr.RecordingStream(APPLICATION_ID, recording_id=_recording_id(name), send_properties=True)


def _scalars(values: dict) -> dict:
    """The entries a property holds: bools, integers, reals, strings (None and containers are left out)."""
    out = {}
    for key, v in values.items():
        if isinstance(v, (bool, str)):
            out[key] = v
        elif isinstance(v, numbers.Integral):
            out[key] = int(v)
        elif isinstance(v, numbers.Real):
            out[key] = float(v)
    return out


def experiment_properties(experiment) -> dict:
    """The ``config`` property of a run: the config's name, architecture, time step [s], duration [s],
    channel delays [samples] and environment."""
    sim = experiment.sim
    d_ms, d_sm = experiment.channel.delays
    return {"name": experiment.name, "architecture": experiment.architecture.type, "dt": sim.dt,
            "duration": sim.duration, "delay_ms": d_ms, "delay_sm": d_sm,
            "environment": experiment.environment.type}


def send_properties(rec, *, name: str, command: str, config: dict | None = None, metrics: dict | None = None) -> None:
    """The recording's properties, as the viewer's recording panel and a catalog show them.

    Args:
        name: the recording name (the config's name, or ``estimate <input>``).
        command: the ``teleop-mj`` command that wrote it, stored in ``config``.
        config: more ``config`` entries (scalars; see :func:`experiment_properties`); its ``name`` entry
            defaults to the recording name.
        metrics: the ``metrics`` property (its scalar entries; None values are left out).
    """
    import rerun as rr

    rec.send_recording_name(name)
    rec.send_property("config", rr.AnyValues(**_scalars({"name": name, "command": command, **(config or {})})))
    if metrics:
        scalars = _scalars(metrics)
        if scalars:
            rec.send_property("metrics", rr.AnyValues(**scalars))


def entity_of(name: str) -> str:
    return f"plots/{panel_of(name)}/{name}"


def blueprint(panels: Iterable[str], *, title: str = "teleop-mj", scene: bool = False):
    """Time-series views for the given panels, with the 3D scene (if ``scene``), config and metrics beside them."""
    import rerun.blueprint as rrb

    views = [rrb.TimeSeriesView(origin=f"plots/{p}", name=PANELS[p]) for p in PANELS if p in set(panels)]
    docs = [rrb.TextDocumentView(origin="metrics", name="Metrics"), rrb.TextDocumentView(origin="config", name="Config")]
    if scene:
        eye = rrb.EyeControls3D(position=(0.45, -1.5, 0.8), look_target=(0.45, 0.2, 0.0), eye_up=(0.0, 0.0, 1.0))
        side = rrb.Vertical(rrb.Spatial3DView(origin="scene", name="Scene 3D", eye_controls=eye), rrb.Tabs(*docs),
                            row_shares=[3, 2])
        shares = [3, 2]
    else:
        side = rrb.Vertical(*docs)
        shares = [3, 1]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Grid(*views, grid_columns=2 if len(views) > 3 else 1), side, column_shares=shares),
        rrb.TimePanel(state="collapsed"),
    )


def _xyzw(quat) -> tuple[float, float, float, float]:
    """MuJoCo (w, x, y, z) -> Rerun (x, y, z, w)."""
    return (quat[1], quat[2], quat[3], quat[0])


def _rotate(quat, v) -> np.ndarray:
    """Rotate vector v (3,) by the unit quaternion (w, x, y, z)."""
    w, x, y, z = quat
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r @ np.asarray(v, dtype=float)


def _shape(shape):
    """The Rerun archetype of one geom, in its body's frame."""
    import rerun as rr

    colors = [tuple(int(round(255 * c)) for c in shape.rgba)]
    quats = [_xyzw(shape.quat)]
    solid = rr.components.FillMode.Solid
    r, h = shape.size[0], shape.size[1]
    if shape.kind == "box":
        return rr.Boxes3D(half_sizes=[shape.size], centers=[shape.pos], quaternions=quats, colors=colors, fill_mode=solid)
    if shape.kind == "plane":  # MuJoCo planes are infinite; draw the rendered extent as a thin slab
        half = (shape.size[0], shape.size[1], 0.0005)
        return rr.Boxes3D(half_sizes=[half], centers=[shape.pos], quaternions=quats, colors=colors, fill_mode=solid)
    if shape.kind == "capsule":  # MuJoCo: centred, along local z; Rerun: from its translation along +z
        start = np.asarray(shape.pos) - _rotate(shape.quat, (0.0, 0.0, h))
        return rr.Capsules3D(lengths=[2 * h], radii=[r], translations=[start], quaternions=quats, colors=colors)
    if shape.kind == "cylinder":
        return rr.Cylinders3D(lengths=[2 * h], radii=[r], centers=[shape.pos], quaternions=quats, colors=colors,
                              fill_mode=solid)
    return rr.Ellipsoids3D(half_sizes=[(r, r, r)], centers=[shape.pos], colors=colors, fill_mode=solid)


def _send_scene_static(rec, scene, signals_present: Iterable[str]) -> None:
    """Geometry (static), fixed bodies' transforms (static), force-arrow styling (static)."""
    import rerun as rr

    present = set(signals_present)
    rec.log("scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for body in scene.bodies:
        path = f"scene/{body.name}"
        for shape in body.shapes:
            rec.log(f"{path}/{shape.name}", _shape(shape), static=True)
        if body.joint is None or body.joint not in present:
            rec.log(path, rr.Transform3D(translation=body.pos, quaternion=_xyzw(body.quat)), static=True)
            continue
        force = _FORCES.get(body.joint)
        if force in present:
            top = max(s.top for s in body.shapes) + 0.03
            colour = tuple(int(round(255 * c)) for c in body.shapes[0].rgba[:3])
            rec.log(f"{path}/{force}", rr.Arrows3D.from_fields(origins=[(0.0, 0.0, top)], colors=[colour],
                                                               radii=0.006, labels=[force]), static=True)


def _send_scene_frames(rec, scene, t: np.ndarray, signals: dict[str, np.ndarray], idx: np.ndarray) -> int:
    """Transforms and force arrows of the moving bodies at the samples ``idx`` of ``t``; returns frames sent."""
    import rerun as rr

    if idx.size == 0:
        return 0
    times = [rr.TimeColumn(TIMELINE, duration=t[idx])]
    for body in scene.bodies:
        if body.joint is None or body.joint not in signals:
            continue
        path = f"scene/{body.name}"
        translation = body.positions(np.asarray(signals[body.joint])[idx])
        extra = {}
        if tuple(body.quat) != (1.0, 0.0, 0.0, 0.0):  # a translation row resets the rotation: repeat it
            extra["quaternion"] = np.repeat([_xyzw(body.quat)], idx.size, axis=0)
        rec.send_columns(path, indexes=times, columns=rr.Transform3D.columns(translation=translation, **extra))
        force = _FORCES.get(body.joint)
        if force in signals:
            vectors = np.asarray(signals[force])[idx, None] * FORCE_SCALE * np.asarray(body.axis)[None, :]
            rec.send_columns(f"{path}/{force}", indexes=times, columns=rr.Arrows3D.columns(vectors=vectors))
    return int(idx.size)


def send_scene(rec, scene, signals: dict[str, np.ndarray], *, rate: float) -> int:
    """Log the 3D scene of a finished trace to ``rec``: geometry once, transforms at ``rate`` [Hz].

    Args:
        scene: from :func:`teleop_mj.output.scene.from_experiment`.
        signals: the trace; ``t`` [s] and the joint signals (``x_m``, ``x_s`` [m]), forces ``f_h``, ``f_e`` [N].
        rate: display rate [Hz] (> 0).

    Returns:
        The number of frames (transform rows per moving body).
    """
    from teleop_mj.output.scene import display_indices

    t = np.asarray(signals["t"], dtype=float)
    _send_scene_static(rec, scene, signals)
    if t.size < 2:
        return 0
    return _send_scene_frames(rec, scene, t, signals, display_indices(t.size, float(t[1] - t[0]), rate))


@functools.lru_cache(maxsize=None)
def _series_style(sig: str):
    """The static styling of a series, built once per process (building it costs ~0.8 ms each)."""
    import rerun as rr

    return rr.SeriesLines(names=sig, colors=[_COLOURS[sig]] if sig in _COLOURS else None)


def _style(rec, sig: str, *, entity: str | None = None) -> None:
    rec.log(entity or entity_of(sig), _series_style(sig), static=True)


#: Samples per ``send_columns`` call when a finished trace is sent; before each block after the first the
#: stream is flushed, so the SDK holds at most about one block at a time and writing a recording needs
#: ~40 MB whatever the trace's length (one call per signal for the whole trace held ~385 B per sample:
#: 220 MiB for 600 s at 1 kHz; blocks of 16384 samples ~30 MB). 32768 is above the seed's 20 s at 1 kHz, so
#: such a run's recording is never flushed half-way and is encoded while the rest is built.
SEND_BLOCK = 32768
#: Longest wait [s] for a flush of the file sink (milliseconds normally). A sink that failed (a disk that
#: filled while writing) can otherwise leave the flush waiting for ever; past this it raises, and the
#: caller reports the full disk (:mod:`teleop_mj.io.outputs`).
FLUSH_TIMEOUT = 60.0


def _send_series(rec, signals: dict[str, np.ndarray], *, skip: Iterable[str] = (), style: bool = True) -> set[str]:
    """Every (n,) series of the trace (but ``skip``), sent as columns in blocks of :data:`SEND_BLOCK`
    samples; returns the panels used. A (n, d) signal (MJCF devices) is not sent here: it is one
    multi-scalar entity of :mod:`teleop_mj.output.axes` (:func:`write_rrd` sends both)."""
    import rerun as rr

    t = np.asarray(signals["t"], dtype=float)
    skip = set(skip)
    panels = set()
    series = []
    for sig, values in signals.items():
        if sig == "t":
            continue
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape:
            continue  # not a time series
        panels.add(panel_of(sig))
        if sig in skip:
            continue
        if style:
            _style(rec, sig)
        series.append((entity_of(sig), values))
    for k0 in range(0, max(t.size, 1), SEND_BLOCK):
        if k0:  # the previous block reaches the sinks before the next one is built; the last one is left
            rec.flush(timeout_sec=FLUSH_TIMEOUT)  # to the caller's final flush, so its encoding overlaps what follows
        k1 = min(k0 + SEND_BLOCK, t.size)
        times = [rr.TimeColumn(TIMELINE, duration=t[k0:k1])]
        offsets = _unit_offsets(k1 - k0)
        for entity, values in series:
            rec.send_columns(entity, indexes=times, columns=_scalar_column(values[k0:k1], offsets))
    return panels


def _unit_offsets(n: int) -> np.ndarray:
    """(n + 1,) int32 offsets 0, 1, ..., n: one scalar per row of a column."""
    return np.arange(n + 1, dtype=np.int32)


def _scalar_column(values: np.ndarray, offsets: np.ndarray) -> list:
    """The ``Scalars`` column of one series, one value per row: what ``rr.Scalars.columns(scalars=values)``
    sends, built from the (shared) ``offsets`` of :func:`_unit_offsets` (a third of its Python cost: the
    archetype's validation, the partition's ``ones``/``cumsum``, repeated per signal)."""
    import rerun as rr

    return [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(values), offsets=offsets)]


def _send_documents(rec, config_yaml: str, metrics: dict) -> None:
    import rerun as rr

    rec.log("config", rr.TextDocument(config_yaml, media_type=rr.MediaType.TEXT), static=True)
    rec.log(
        "metrics",
        rr.TextDocument(json.dumps(metrics, indent=2, default=str), media_type=rr.MediaType.TEXT),
        static=True,
    )


def write_rrd(
    path: str | Path,
    signals: dict[str, np.ndarray],
    *,
    config_yaml: str | Callable[[], str],
    metrics: dict,
    name: str = "teleop-mj",
    connect: str | None = None,
    scene=None,
    scene_rate: float = 50.0,
    command: str = "run",
    properties: dict | None = None,
    meanwhile: Callable[[], object] | None = None,
    parts=None,
    axes: dict[str, Sequence[str]] | None = None,
) -> Path:
    """Write a recording of a finished trace to ``path`` (and send it to ``connect`` if given).

    Args:
        signals: name -> (n,) array, or (n, d) (MJCF devices: see ``axes``); must contain ``t`` [s].
        config_yaml: the resolved config, stored as a static text document at ``config``; or a callable
            returning it (called once the series are sent: its cost overlaps their encoding).
        metrics: stored as JSON at ``metrics``, and as the ``metrics`` recording property.
        name: the recording name (the experiment's).
        command: the ``teleop-mj`` command writing it (``config`` property).
        properties: more ``config`` property entries (:func:`experiment_properties`).
        connect: gRPC address of a running viewer (e.g. ``rerun+http://127.0.0.1:9876/proxy``), sent the
            whole recording at the end (see :class:`LiveStream` for streaming during the run).
        scene: the run's :class:`~teleop_mj.output.scene.Scene`, or a callable returning it (called once the
            series are sent, so that building it overlaps their encoding); None: no 3D view.
        scene_rate: display rate of the 3D scene [Hz].
        meanwhile: called once, when everything has been handed to the SDK and before the final flush: other
            work (the run directory's other files) done while the SDK's writer thread still encodes and
            writes the recording (its LZ4 compression is most of a recording's cost), instead of after it.
            An exception from it propagates (the recording is still closed).
        parts: the articulated scene of MJCF devices (:func:`teleop_mj.output.articulated.run_parts`), a list
            of :class:`~teleop_mj.output.articulated.Part` or a callable returning it (called when ``scene``
            would be); sent at ``scene_rate`` [Hz] (:func:`~teleop_mj.output.articulated.send_articulated`).
        axes: signal -> the names of its d columns, for the (n, d) signals (MJCF devices), each sent as one
            multi-scalar entity with lines ``<name>/<axis>`` (:func:`teleop_mj.output.axes.send_axes`; a
            signal not named here: :func:`teleop_mj.output.axes.axis_names`'s default).
    """
    import rerun as rr

    path = Path(path)
    rec = new_stream(name)
    sinks = [rr.FileSink(str(path))]
    if connect:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks)
    try:
        # the series first: they are most of what the SDK's writer thread encodes (LZ4, ~0.7 µs per sample
        # of 9 signals), and it encodes them while this thread builds the rest (properties, documents, scene,
        # blueprint, the caller's other files); the order of a recording's messages does not matter to it
        from teleop_mj.output import axes as per_axis

        panels = _send_series(rec, signals)
        vectors = per_axis.send_axes(rec, signals, axes=axes) if per_axis.vector_signals(signals) else {}
        send_properties(rec, name=name, command=command, config=properties, metrics=metrics)
        _send_documents(rec, config_yaml() if callable(config_yaml) else config_yaml, metrics)
        if callable(scene):
            scene = scene()
        if scene is not None:
            send_scene(rec, scene, signals, rate=scene_rate)
        if callable(parts):
            parts = parts()
        if parts:
            from teleop_mj.output import articulated

            articulated.send_articulated(rec, parts, signals, rate=scene_rate)
        if vectors or parts:
            eye = articulated.eye(parts) if parts else None
            rec.send_blueprint(per_axis.blueprint(panels, vectors, title=name, scene=bool(parts) or scene is not None,
                                                  eye=eye))
        else:  # the 1-DoF layout, as it has always been
            rec.send_blueprint(blueprint(panels, title=name, scene=scene is not None))
        if meanwhile is not None:
            meanwhile()
        rec.flush(timeout_sec=FLUSH_TIMEOUT)
    finally:
        rec.disconnect()
    return path


# --------------------------------------------------------------------------------------------------------
# Live streaming

_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def normalise_address(address: str | int) -> str:
    """A viewer address as a gRPC URL: ``9876`` or ``host:9876`` -> ``rerun+http://host:9876/proxy``.

    Raises:
        InputError: not a port, ``host:port`` or a ``rerun://``/``rerun+http(s)://`` URL.
    """
    text = str(address).strip()
    if text.isdigit():
        text = f"rerun+http://127.0.0.1:{text}/proxy"
    elif "://" not in text:
        text = f"rerun+http://{text}/proxy"
    parts = urllib.parse.urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = -1
    if parts.scheme not in _SCHEMES or not parts.hostname or port == -1:
        raise InputError(f"--connect {address!r}: expected a port, HOST:PORT or rerun+http://HOST:PORT/proxy")
    return text


def _host_port(url: str) -> tuple[str, int]:
    parts = urllib.parse.urlsplit(url)
    return parts.hostname, parts.port or (443 if parts.scheme == "rerun+https" else 9876)


def has_display() -> bool:
    """True where a native viewer window can open (macOS, Windows, or X11/Wayland with a display set)."""
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class LiveStream:
    """Streams a run to a Rerun viewer while it runs, a block of samples at a time.

    Use it as the simulation loop's hook: ``sim.run(on_block=live, block_steps=live.block_steps)``, then
    ``live.finish(...)`` with the finished trace. The hook only queues ``(k0, k1)``: a sender thread turns
    ``rows[k0:k1]`` (rows of the run's (steps, 8) trace array) into columns and sends them (the Rerun SDK encodes and sends outside the GIL), so the
    loop itself pays about a microsecond per block. When the sender falls behind, it merges the queued
    blocks into one send.

    Args:
        address: the viewer's gRPC address (see :func:`normalise_address`); checked to be listening now.
        experiment: the resolved experiment (name = recording id, dt, ``recording.stream_block`` [s],
            ``recording.scene_rate`` [Hz]).
        x_ref: (steps,) the operator's reference [m], known before the run (sent whole at once), or None.
        extra: names of the signals that will only exist at the end (the coupling's), for the layout.
        spawn: start a native viewer instead of connecting (needs a display).

    Raises:
        InputError: nothing listens at ``address``, or ``spawn`` without a display.
    """

    def __init__(self, address: str | None = None, *, experiment, x_ref: np.ndarray | None = None,
                 extra: Iterable[str] = (), spawn: bool = False, timeout: float = 2.0) -> None:
        import queue
        import threading

        import rerun as rr

        from teleop_mj.output.scene import from_experiment

        if spawn and not has_display():
            raise InputError("--spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); start a viewer "
                             "elsewhere and pass --connect ADDRESS, or open recording.rrd later")
        self.url = None if spawn else normalise_address(address if address is not None else 9876)
        if self.url is not None:
            host, port = _host_port(self.url)
            try:
                socket.create_connection((host, port), timeout=timeout).close()
            except OSError as exc:
                raise InputError(f"--connect {address}: no Rerun viewer or server listening at {host}:{port} "
                                 f"({exc.strerror or exc})") from None
        self.names = BASE_SIGNALS
        self.dt = experiment.sim.dt
        rec_cfg = experiment.recording
        self.block_steps = max(1, int(round(rec_cfg.stream_block / self.dt)))
        self.scene_rate = rec_cfg.scene_rate
        self.scene = from_experiment(experiment) if self.scene_rate > 0 else None
        self.x_ref = None if x_ref is None else np.asarray(x_ref, dtype=float)
        self.blocks = 0  # blocks handed over by the loop
        self.sends = 0  # sends made by the sender thread (fewer than blocks when it merged some)
        self.frames = 0  # 3D frames sent
        self._rec = rec = new_stream(experiment.name)
        if spawn:
            rec.spawn(connect=True)
        else:
            rec.set_sinks(rr.GrpcSink(self.url))
        self._name = experiment.name
        self._properties = experiment_properties(experiment)
        send_properties(rec, name=self._name, command="run", config=self._properties)
        streamed = list(self.names) + (["x_ref"] if self.x_ref is not None else [])
        for sig in streamed:
            _style(rec, sig)
        if self.scene is not None:
            _send_scene_static(rec, self.scene, streamed)
        panels = {panel_of(n) for n in streamed} | {panel_of(n) for n in extra}
        rec.send_blueprint(blueprint(panels, title=experiment.name, scene=self.scene is not None))
        if self.x_ref is not None:  # known in advance: one send, and the viewer shows where the run is going
            times = [rr.TimeColumn(TIMELINE, duration=np.arange(self.x_ref.size) * self.dt)]
            rec.send_columns(entity_of("x_ref"), indexes=times, columns=rr.Scalars.columns(scalars=self.x_ref))
        self._rows: np.ndarray | None = None
        self._handed = 0  # samples handed over by the loop
        self._sent = 0  # samples sent (or skipped after an error)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._sender, name="teleop-mj-live", daemon=True)
        self._thread.start()

    def __call__(self, k0: int, k1: int, rows: np.ndarray) -> None:
        """The loop's hook: samples ``k0 .. k1-1`` (``rows[k0:k1]``, (steps, 8) in ``BASE_SIGNALS`` order) are done."""
        self._rows = rows  # the loop writes only later rows; the sender reads the finished slice
        self._handed = k1
        self._queue.put((k0, k1))
        self.blocks += 1

    def _sender(self) -> None:
        import queue

        while True:
            item = self._queue.get()
            if item is None:
                return
            k0, k1 = item
            try:  # merge whatever queued up meanwhile (contiguous by construction)
                while True:
                    nxt = self._queue.get_nowait()
                    if nxt is None:
                        self._queue.put(None)
                        break
                    k1 = nxt[1]
            except queue.Empty:
                pass
            if self._error is None:
                try:
                    self._send(k0, k1, self._rows)
                except BaseException as exc:  # reported by finish(); the run itself goes on
                    self._error = exc
            self._sent = k1

    def _send(self, k0: int, k1: int, rows: np.ndarray) -> None:
        import rerun as rr

        if k1 <= k0:
            return
        block = np.array(rows[k0:k1], dtype=float).reshape(k1 - k0, len(self.names))
        t = np.arange(k0, k1) * self.dt
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        rec = self._rec
        offsets = _unit_offsets(k1 - k0)
        for j, sig in enumerate(self.names):
            rec.send_columns(entity_of(sig), indexes=times, columns=_scalar_column(block[:, j], offsets))
        if self.scene is not None:
            from teleop_mj.output.scene import display_indices

            idx = display_indices(k1, self.dt, self.scene_rate, start=k0) - k0
            cols = {sig: block[:, j] for j, sig in enumerate(self.names)}
            self.frames += _send_scene_frames(rec, self.scene, t, cols, idx)
        self.sends += 1

    def _drain(self) -> None:
        """Wait until the sender has sent every queued block, and stop it."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()

    def finish(self, signals: dict[str, np.ndarray], *, config_yaml: str, metrics: dict,
               timeout: float = 10.0) -> None:
        """Send what the loop did not have (the coupling's and sensors' signals), the config and metrics;
        flush (at most ``timeout`` [s]) and close.

        Raises:
            RuntimeError: sending a block failed (the cause is chained).
        """
        streamed = set(self.names) | ({"x_ref"} if self.x_ref is not None else set())
        try:
            self._drain()
            if self._error is not None:
                raise RuntimeError(f"live stream to {self.url or 'the spawned viewer'} failed") from self._error
            _send_series(self._rec, signals, skip=streamed)
            _send_documents(self._rec, config_yaml, metrics)
            send_properties(self._rec, name=self._name, command="run", config=self._properties, metrics=metrics)
            self._rec.flush(timeout_sec=timeout)
        finally:
            self.close()

    def flush(self, timeout: float = 10.0) -> None:
        """Block until the blocks handed over so far have been sent and have left (at most ``timeout`` [s])."""
        import time

        deadline = time.monotonic() + timeout
        while self._sent < self._handed and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.005)
        self._rec.flush(timeout_sec=max(deadline - time.monotonic(), 0.1))

    def close(self) -> None:
        """Stop the sender and disconnect (idempotent)."""
        self._drain()
        if self._rec is not None:
            self._rec.disconnect()
            self._rec = None
