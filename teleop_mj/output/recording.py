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
           "RecordingWriter", "RECORD_BLOCK", "blueprint", "send_scene", "send_properties", "experiment_properties", "new_stream",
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
    _send_metrics_property(rec, metrics)


def _send_metrics_property(rec, metrics: dict | None) -> None:
    """The ``metrics`` recording property (the scalar entries; nothing when there are none)."""
    import rerun as rr

    scalars = _scalars(metrics or {})
    if scalars:
        rec.send_property("metrics", rr.AnyValues(**scalars))


def entity_of(name: str) -> str:
    return f"plots/{panel_of(name)}/{name}"


def blueprint(panels: Iterable[str], *, title: str = "teleop-mj", scene: bool = False):
    """Time-series views for the given panels, with the 3D scene (if ``scene``), config and metrics beside them."""
    import rerun.blueprint as rrb

    views = [rrb.TimeSeriesView(origin=f"plots/{p}", name=PANELS[p]) for p in PANELS if p in set(panels)]
    return layout(views, scene=scene)


#: Where the 3D view's camera starts: (position, look target) [m] (the 1-DoF scene's).
EYE = ((0.45, -1.5, 0.8), (0.45, 0.2, 0.0))


def layout(views: list, *, scene: bool = False, eye: tuple[tuple[float, ...], tuple[float, ...]] | None = None):
    """The recording's layout: the time-series ``views`` in a grid, beside them the 3D scene (if ``scene``,
    its camera at ``eye`` = (position, look target) [m], default :data:`EYE`) over the metrics and config."""
    import rerun.blueprint as rrb

    docs = [rrb.TextDocumentView(origin="metrics", name="Metrics"), rrb.TextDocumentView(origin="config", name="Config")]
    if scene:
        position, target = eye or EYE
        controls = rrb.EyeControls3D(position=position, look_target=target, eye_up=(0.0, 0.0, 1.0))
        side = rrb.Vertical(rrb.Spatial3DView(origin="scene", name="Scene 3D", eye_controls=controls),
                            rrb.Tabs(*docs), row_shares=[3, 2])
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
    """Transforms and force arrows of the moving bodies at the samples ``idx`` of ``t``; returns frames sent.

    The columns are built from their component batches directly: the same descriptors and arrow data as
    ``rr.Transform3D.columns(translation=..., quaternion=...)`` and ``rr.Arrows3D.columns(vectors=...)``
    (tests/test_recording_fast.py), at a tenth of the archetypes' Python cost (a run streams them per block).
    """
    import rerun as rr

    if idx.size == 0:
        return 0
    times = [rr.TimeColumn(TIMELINE, duration=t[idx])]
    offsets = _unit_offsets(idx.size)
    for body in scene.bodies:
        if body.joint is None or body.joint not in signals:
            continue
        path = f"scene/{body.name}"
        translation = body.positions(np.asarray(signals[body.joint])[idx])
        cols = [rr.ComponentColumn(rr.Transform3D.descriptor_translation(),
                                   rr.components.Translation3DBatch(translation), offsets=offsets)]
        if tuple(body.quat) != (1.0, 0.0, 0.0, 0.0):  # a translation row resets the rotation: repeat it
            cols.append(rr.ComponentColumn(rr.Transform3D.descriptor_quaternion(), rr.components.RotationQuatBatch(
                np.repeat([_xyzw(body.quat)], idx.size, axis=0)), offsets=offsets))
        rec.send_columns(path, indexes=times, columns=cols)
        force = _FORCES.get(body.joint)
        if force in signals:
            vectors = np.asarray(signals[force])[idx, None] * FORCE_SCALE * np.asarray(body.axis)[None, :]
            rec.send_columns(f"{path}/{force}", indexes=times, columns=[rr.ComponentColumn(
                rr.Arrows3D.descriptor_vectors(), rr.components.Vector3DBatch(vectors), offsets=offsets)])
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


def _style(rec, sig: str) -> None:
    rec.log(entity_of(sig), _series_style(sig), static=True)


#: Most samples per ``send_columns`` call; before a piece that would take the samples sent since the last
#: flush past it, the stream is flushed, so the SDK holds at most about one such block at a time and
#: writing a recording needs ~40 MB whatever the trace's length (one call per signal for the whole trace
#: held ~385 B per sample: 220 MiB for 600 s at 1 kHz; blocks of 16384 samples ~30 MB). 32768 is above the
#: seed's 20 s at 1 kHz, so such a run's recording is never flushed half-way.
SEND_BLOCK = 32768
#: Samples the loop runs between two hand-overs to :class:`RecordingWriter` when a run streams its
#: recording: the SDK's writer thread compresses block i while the engine computes block i + 1, and what is
#: left after the loop is the last block's send and compression (~0.05 µs per sample and signal). Smaller
#: blocks shorten that tail but cost ~30 µs per signal and block in ``send_columns`` and ~0.3 ms per call of
#: the engine (its laws' addresses looked up again each call); the loop's own block (4096, ``CHUNK``) was
#: best measured (docs/design.md, "The recording, written while the run runs").
RECORD_BLOCK = 4096
#: Free bytes under which the recording's file system counts as full (the run directory's staging uses the
#: same threshold to recognise a full disk behind Rerun's errors).
FULL_BELOW = 64 * 1024
#: Longest wait [s] for a flush of the file sink (milliseconds normally). A sink that failed (a disk that
#: filled while writing) can otherwise leave the flush waiting for ever; past this it raises, and the
#: caller reports the full disk (:mod:`teleop_mj.io.outputs`).
FLUSH_TIMEOUT = 60.0


#: What the SDK writes to the file, with a margin: bytes per scalar row (36 before LZ4: 16 row id, 8 time, 4
#: offset, 8 value; 20-22 measured after it, random values included; the run's free-space check counts
#: 21), per 3D-frame row, and for the rest (styling, scene geometry, documents, blueprint).
ROW_BYTES, FRAME_BYTES, STATIC_BYTES = 28, 64, 256 * 1024


def _room(path: Path, pending: int) -> None:
    """Make sure the SDK can write ``pending`` more bytes to ``path`` before it is asked to flush.

    Rerun's file sink only logs a write error, and a flush during which its writer fails (a full disk)
    never returns, nor does the disconnect after it. So a flush is never asked of a disk that cannot take
    what is pending: then the recording's own file is emptied (its blocks freed: the run directory is lost
    anyway, and the SDK's last writes now fit) and ENOSPC is raised instead.

    Raises:
        OSError: ENOSPC, when the file system holding ``path`` has less than ``pending`` + :data:`FULL_BELOW`
            bytes free.
    """
    import errno

    if _fits(path, pending):
        return
    try:
        os.truncate(path, 0)
    except OSError:
        pass
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def _fits(path: Path, pending: int) -> bool:
    """Whether the file system holding ``path`` has ``pending`` + :data:`FULL_BELOW` bytes free (True where
    it cannot be asked)."""
    try:
        st = os.statvfs(path.parent)
    except OSError:
        return True
    return st.f_bavail * st.f_frsize >= pending + FULL_BELOW


def _unit_offsets(n: int) -> np.ndarray:
    """(n + 1,) int32 offsets 0, 1, ..., n: one scalar per row of a column."""
    return np.arange(n + 1, dtype=np.int32)


def _scalar_column(values: np.ndarray, offsets: np.ndarray) -> list:
    """The ``Scalars`` column of one series, one value per row: what ``rr.Scalars.columns(scalars=values)``
    sends, built from the (shared) ``offsets`` of :func:`_unit_offsets` (a third of its Python cost: the
    archetype's validation, the partition's ``ones``/``cumsum``, repeated per signal)."""
    import pyarrow as pa
    import rerun as rr

    # a float64 arrow array over the values' own buffer (a contiguous float64 slice is not copied; the
    # batch's own conversion copies it through ``flatten``), which the batch takes as it is
    values = pa.array(np.ascontiguousarray(values, dtype=np.float64), type=pa.float64())
    return [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(values), offsets=offsets)]


def _send_config(rec, config_yaml: str) -> None:
    import rerun as rr

    rec.log("config", rr.TextDocument(config_yaml, media_type=rr.MediaType.TEXT), static=True)


def _send_metrics(rec, metrics: dict) -> None:
    import rerun as rr

    rec.log("metrics", rr.TextDocument(json.dumps(metrics, indent=2, default=str), media_type=rr.MediaType.TEXT),
            static=True)


def _send_documents(rec, config_yaml: str, metrics: dict) -> None:
    _send_config(rec, config_yaml)
    _send_metrics(rec, metrics)


def _time_series(signals: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """The (n,) time series of ``signals`` (but ``t``): name -> (n,) float64. A (n, d) signal (MJCF devices)
    is not one: it is one multi-scalar entity of :mod:`teleop_mj.output.axes`."""
    out = {}
    for sig, values in signals.items():
        if sig == "t":
            continue
        values = np.asarray(values, dtype=float)
        if values.shape == (n,):
            out[sig] = values
    return out


class RecordingWriter:
    """Writes one recording, block by block, while its samples are produced; what a run and ``write_rrd``
    both use, so a recording streamed during the run and one written from a finished trace are one thing.

    The series are sent as columns (``send_columns``, one call per signal and block of samples) by a
    sender thread: during a run the engine computes without the GIL (``run_block`` is ``nogil``), so the
    sender builds the columns and Rerun's own writer thread encodes and compresses them (LZ4, most of a
    recording's cost) on the other core while the loop runs, instead of after it. Everything that does
    not depend on the results is sent from the sender thread before the first block (the recording's name
    and ``config`` property, the series' styling, the 3D scene's geometry, the ``config`` document, the
    blueprint); the 3D frames go with their blocks. What needs the finished run (derived signals, the
    ``metrics`` document and property) is sent by :meth:`finish`.

    Use: ``start(series)`` (the loop's ``on_start``), ``writer(k0, k1, rows)`` (its ``on_block``: samples
    ``0 .. k1-1`` of every series are final), then ``finish(signals, metrics=...)``; ``close()`` on
    failure. The samples' times are ``k * dt`` (the loop's ``t``), or the ``t`` given to :meth:`start`.

    Args:
        path: the ``.rrd`` file; connect: also send to this viewer address (gRPC).
        name: the recording name (the experiment's); command: the ``teleop-mj`` command (``config``
            property); properties: more ``config`` property entries (:func:`experiment_properties`).
        dt: the sample time [s] (> 0).
        config_yaml: the resolved config (or a callable returning it, called in the sender thread), stored
            as the ``config`` document before the first block; None: given to :meth:`finish`.
        scene: the run's :class:`~teleop_mj.output.scene.Scene`, or a callable returning it (called in the
            sender thread); None: no 3D view. scene_rate: its display rate [Hz].
        extra: names of series only :meth:`finish` will have (derived ones), for the blueprint's panels.
        block_steps: samples handed over per send (the loop's block when streaming; default
            :data:`RECORD_BLOCK`).
    """

    def __init__(self, path: str | Path, *, name: str, dt: float, command: str = "run",
                 properties: dict | None = None, config_yaml: str | Callable[[], str] | None = None,
                 scene=None, scene_rate: float = 50.0, extra: Iterable[str] = (), connect: str | None = None,
                 block_steps: int | None = None) -> None:
        import queue
        import threading

        self.path = Path(path)
        self.name, self.command, self.properties = name, command, properties
        self.dt, self.scene_rate = float(dt), float(scene_rate)
        self.block_steps = max(1, int(RECORD_BLOCK if block_steps is None else block_steps))
        self._config_yaml, self._scene, self._extra = config_yaml, scene, tuple(extra)
        self._series: dict[str, np.ndarray] = {}
        self._t: np.ndarray | None = None
        self._blueprint: frozenset | None = None  # the panels of the blueprint sent
        self._posted = 0  # samples handed to the sender
        self._sent = 0  # samples sent
        self._unflushed = 0  # rows (samples x series) sent since the last flush
        self._width = 1  # series of a block: the flush budget is SEND_BLOCK samples of each
        self._pieces = 0  # send_columns rounds made
        self._rows = self._frame_rows = 0  # scalar rows and 3D-frame rows sent (what the file will hold)
        self._flushed = False  # the final flush returned
        self._since_flush = (0, 0, 0)  # (rows, frame rows, file size) at the last flush
        self._named = False  # the name and config properties sent
        self._frames_from = 0  # first sample whose 3D frame is not yet sent
        self._error: BaseException | None = None
        self._connect = connect
        self._rec = None  # opened by the sender thread (a file sink costs ~2 ms to open), used by finish()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._sender, name="teleop-mj-recording", daemon=True)
        self._thread.start()

    # -- the loop's side ---------------------------------------------------------------------------------

    def start(self, series: dict[str, np.ndarray], *, t: np.ndarray | None = None) -> None:
        """The series to send (name -> (steps,) array, read block by block; its time series only) and,
        optionally, their times ``t`` [s] (default ``k * dt``). Queues the static part."""
        t = None if t is None else np.asarray(t, dtype=float)
        steps = len(t) if t is not None else max((len(v) for v in series.values()), default=0)
        self._t = t
        self._series = _time_series(series, steps)
        self._width = max(len(self._series), 1)
        self._queue.put("start")

    def __call__(self, k0: int, k1: int, rows: np.ndarray | None = None) -> None:
        """The loop's ``on_block`` hook: samples ``0 .. k1-1`` are final; hands them over every
        ``block_steps`` samples (about a microsecond: the sender thread does the work)."""
        if k1 - self._posted >= self.block_steps:
            self._posted = k1
            self._queue.put(k1)

    # -- the sender thread -------------------------------------------------------------------------------

    def _open(self) -> None:
        import rerun as rr

        rec = new_stream(self.name)
        sinks = [rr.FileSink(str(self.path))]
        if self._connect:
            sinks.append(rr.GrpcSink(self._connect))
        rec.set_sinks(*sinks)
        self._rec = rec

    def _sender(self) -> None:
        import queue

        try:
            self._open()
        except BaseException as exc:  # reported by finish(); the items are drained unsent
            self._error = exc
        while True:
            item = self._queue.get()
            if item is None:
                return
            if item != "start":  # merge whatever queued up meanwhile: send up to the furthest sample
                try:
                    while True:
                        nxt = self._queue.get_nowait()
                        if not isinstance(nxt, int):
                            self._queue.put(nxt)  # None (stop) or nothing else: handled next round
                            break
                        item = nxt
                except queue.Empty:
                    pass
            if self._error is not None:
                continue  # already failed: finish() reports it; keep draining
            try:
                if item == "start":
                    self._prologue()
                else:
                    self._send_to(item)
            except BaseException as exc:
                self._error = exc

    def _prologue(self) -> None:
        """What does not depend on the results: styling, the scene's geometry, the config document, the
        blueprint (its panels: the series' and the announced ``extra`` ones)."""
        rec = self._rec
        send_properties(rec, name=self.name, command=self.command, config=self.properties)  # metrics: finish()
        self._named = True
        if callable(self._config_yaml):
            self._config_yaml = self._config_yaml()
        if self._config_yaml is not None:
            _send_config(rec, self._config_yaml)
        if callable(self._scene):
            self._scene = self._scene()
        for sig in self._series:
            _style(rec, sig)
        if self._scene is not None:
            _send_scene_static(rec, self._scene, list(self._series) + ["t"])
        panels = frozenset(panel_of(s) for s in (*self._series, *self._extra))
        self._blueprint = panels
        rec.send_blueprint(blueprint(panels, title=self.name, scene=self._scene is not None))  # ~10 ms

    def _times(self, k0: int, k1: int) -> np.ndarray:
        return self._t[k0:k1] if self._t is not None else np.arange(k0, k1) * self.dt

    def _send_to(self, n: int) -> None:
        """Send samples ``self._sent .. n-1`` of every series, in pieces of at most :data:`SEND_BLOCK` (an
        empty trace: one empty piece, so its entities exist). Before a piece that would take the rows sent
        since the last flush past :data:`SEND_BLOCK` samples of every series, the stream is flushed (a few
        derived series sent after a run's blocks do not make it wait)."""
        import rerun as rr

        rec = self._rec
        while self._sent < n or not self._pieces:
            k0 = self._sent
            k1 = min(n, k0 + SEND_BLOCK)
            rows = (k1 - k0) * len(self._series)
            self._make_room(rows * ROW_BYTES)  # the sink must never meet a full disk (see _room)
            if self._unflushed and self._unflushed + rows > SEND_BLOCK * self._width:
                rec.flush(timeout_sec=FLUSH_TIMEOUT)  # the SDK holds at most about one block
                self._flushed_now()
                self._unflushed = 0
            times = [rr.TimeColumn(TIMELINE, duration=self._times(k0, k1))]
            offsets = _unit_offsets(k1 - k0)
            for sig, values in self._series.items():
                rec.send_columns(entity_of(sig), indexes=times, columns=_scalar_column(values[k0:k1], offsets))
            self._send_frames(k1)
            self._sent = k1
            self._unflushed += rows
            self._rows += rows
            self._pieces += 1

    def _send_frames(self, k1: int) -> None:
        """The 3D frames of samples ``self._frames_from .. k1-1`` (none while fewer than 2 samples exist:
        a one-sample trace has no display grid)."""
        from teleop_mj.output.scene import display_indices

        if self._scene is None or k1 < 2:
            return
        dt = float(self._t[1] - self._t[0]) if self._t is not None else self.dt
        idx = display_indices(k1, dt, self.scene_rate, start=self._frames_from)
        if idx.size:
            k0 = int(idx[0])
            frames = {s: v for s, v in self._series.items() if s in _SCENE_SIGNALS}
            self._frame_rows += 4 * _send_scene_frames(self._rec, self._scene, self._times(k0, k1),
                                                       {s: v[k0:k1] for s, v in frames.items()}, idx - k0)
        self._frames_from = k1

    # -- the end -----------------------------------------------------------------------------------------

    def _drain(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()

    def finish(self, signals: dict[str, np.ndarray], *, metrics: dict, config_yaml: str | Callable[[], str] | None = None,
               meanwhile: Callable[[], object] | None = None, meanwhile_bytes: int = 0) -> Path:
        """Send the rest and close: the samples not yet sent (up to ``len(signals["t"])``: by the sender
        thread, while this one runs ``meanwhile()``, other work such as the run directory's other files), the
        series of ``signals`` the writer did not have (derived ones), the ``config`` document (if not given
        before), ``metrics`` (document and property), the blueprint if its panels were not those announced;
        then one flush.

        ``meanwhile_bytes``: about what ``meanwhile`` writes on the recording's file system. When it and all
        the SDK may still write do not surely fit, ``meanwhile`` runs after the final flush instead (so it
        never makes the SDK meet a full disk, :func:`_room`).

        Raises:
            whatever failed in the sender thread (re-raised here), or in ``meanwhile``; OSError (ENOSPC)
            when the disk cannot take the rest; the recording is closed in every case.
        """
        try:
            t = np.asarray(signals["t"], dtype=float)
            n = t.size
            self._queue.put(n)  # the last samples; the sender sends them while this thread goes on
            self._queue.put(None)
            # meanwhile writes beside the SDK when both surely fit (what is still to send counted whole):
            # its work overlaps the last block's; else after the final flush, when the SDK writes no more
            later = meanwhile
            unsent = (n - self._sent) * len(self._series) + n * max(len(signals) - 1 - len(self._series), 0)
            if meanwhile is not None and _fits(self.path, self._pending() + unsent * ROW_BYTES + meanwhile_bytes):
                later = None
                meanwhile()
            self._drain()
            if self._error is not None:
                raise self._error
            rec = self._rec
            rest = {s: v for s, v in _time_series(signals, n).items() if s not in self._series}
            if rest:
                for sig in rest:
                    _style(rec, sig)
                self._series, self._t, self._sent, self._pieces, self._frames_from = rest, t, 0, 0, n
                self._send_to(n)
            if self._config_yaml is None and config_yaml is not None:
                _send_config(rec, config_yaml() if callable(config_yaml) else config_yaml)
            _send_metrics(rec, metrics)
            if not self._named:
                send_properties(rec, name=self.name, command=self.command, config=self.properties)
            _send_metrics_property(rec, metrics)
            panels = frozenset(panel_of(s) for s in _time_series(signals, n))
            if self._blueprint != panels:  # not sent yet, or the derived signals were not those announced
                rec.send_blueprint(blueprint(panels, title=self.name, scene=self._scene is not None))
            self._make_room()
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
            self._flushed = True
            if later is not None:
                later()
        finally:
            self.close()
        return self.path

    def _size(self) -> int:
        try:
            return os.path.getsize(self.path)
        except OSError:
            return 0

    def _pending(self) -> int:
        """At most what the SDK may still write [bytes]: what was sent since the last flush (all before it
        is in the file), less what the file grew by since."""
        rows, frames, size = self._since_flush
        bound = (self._rows - rows) * ROW_BYTES + (self._frame_rows - frames) * FRAME_BYTES + STATIC_BYTES
        return max(bound - (self._size() - size), 0)

    def _make_room(self, extra: int = 0) -> None:
        """Before more is sent, a flush or the disconnect: the disk can take what the SDK may still write,
        and ``extra`` bytes more (:func:`_room`)."""
        _room(self.path, self._pending() + extra)

    def _flushed_now(self) -> None:
        self._since_flush = (self._rows, self._frame_rows, self._size())

    def close(self) -> None:
        """Stop the sender thread and disconnect (idempotent; what was sent so far stays in the file, unless
        the disk cannot take it: then the file is emptied first, see :func:`_room`)."""
        self._drain()
        if self._rec is not None:
            rec, self._rec = self._rec, None
            if not self._flushed:  # a failure: what the SDK still holds must fit, or the disconnect hangs
                try:
                    self._make_room()
                except OSError:
                    pass  # reported by finish() or by the caller's own error
            rec.disconnect()


def _send_series(rec, signals: dict[str, np.ndarray], *, skip: Iterable[str] = ()) -> set[str]:
    """Every (n,) time series of a finished trace (but ``skip``), styled and sent as columns in pieces of
    :data:`SEND_BLOCK` samples, the stream flushed between them (the live stream's signals it did not have);
    returns the panels used."""
    import rerun as rr

    t = np.asarray(signals["t"], dtype=float)
    series = {s: v for s, v in _time_series(signals, t.size).items() if s not in set(skip)}
    for sig in series:
        _style(rec, sig)
    for k0 in range(0, max(t.size, 1), SEND_BLOCK):
        if k0:
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
        k1 = min(k0 + SEND_BLOCK, t.size)
        times = [rr.TimeColumn(TIMELINE, duration=t[k0:k1])]
        offsets = _unit_offsets(k1 - k0)
        for sig, values in series.items():
            rec.send_columns(entity_of(sig), indexes=times, columns=_scalar_column(values[k0:k1], offsets))
    return {panel_of(s) for s in series}


#: The trace signals the 3D scene reads: the joints and the forces drawn on them.
_SCENE_SIGNALS = frozenset(_FORCES) | frozenset(_FORCES.values())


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
    """Write a recording of a finished trace to ``path`` (and send it to ``connect`` if given): the same
    recording a run streams (:class:`RecordingWriter`), from the whole trace as one block.

    Args:
        signals: name -> (n,) array, or (n, d) (MJCF devices: see ``axes``); must contain ``t`` [s].
        config_yaml: the resolved config, stored as a static text document at ``config``; or a callable
            returning it (called in the writer's sender thread, while the series are prepared).
        metrics: stored as JSON at ``metrics``, and as the ``metrics`` recording property.
        name: the recording name (the experiment's).
        command: the ``teleop-mj`` command writing it (``config`` property).
        properties: more ``config`` property entries (:func:`experiment_properties`).
        connect: gRPC address of a running viewer (e.g. ``rerun+http://127.0.0.1:9876/proxy``), sent the
            whole recording (see :class:`LiveStream` for streaming during the run).
        scene: the run's :class:`~teleop_mj.output.scene.Scene`, or a callable returning it (called once,
            in the sender thread); None: no 3D view.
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
    from teleop_mj.output.axes import vector_signals

    if parts is not None or vector_signals(signals):
        return _write_articulated(path, signals, config_yaml=config_yaml, metrics=metrics, name=name,
                                  connect=connect, scene=scene, scene_rate=scene_rate, command=command,
                                  properties=properties, meanwhile=meanwhile, parts=parts, axes=axes)
    t = np.asarray(signals["t"], dtype=float)
    writer = RecordingWriter(path, name=name, dt=float(t[1] - t[0]) if t.size > 1 else 1.0, command=command,
                             properties=properties, config_yaml=config_yaml, scene=scene, scene_rate=scene_rate,
                             connect=connect)
    try:
        writer.start(signals, t=t)
        writer(0, t.size)
        return writer.finish(signals, metrics=metrics, meanwhile=meanwhile)
    finally:
        writer.close()


def _write_articulated(path, signals, *, config_yaml, metrics, name, connect, scene, scene_rate, command,
                       properties, meanwhile, parts, axes) -> Path:
    """:func:`write_rrd` of a trace with (n, d) signals or an articulated scene (MJCF devices), from the
    finished trace: the (n,) series, the (n, d) ones as multi-scalar entities (:mod:`teleop_mj.output.axes`),
    the articulated scene (:mod:`teleop_mj.output.articulated`) and their blueprint."""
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
