"""The articulated 3D scene of a multi-DoF run: every body of each device over time, force arrows, contacts.

The run command calls, once the trace is finished::

    send_articulated(rec, parts, signals, *, rate, force_scale=FORCE_SCALE) -> int   # frames sent

with ``parts`` a list of :class:`Part` (a prefix, a compiled ``mujoco.MjModel``, its joint trace and where it
stands in the scene), ``signals`` the trace (``t`` [s], the joint traces ``q_m``, ``q_s`` (T, nq) [rad or
m], the forces ``f_h``, ``f_e`` (T, d) [N]) and ``rate`` the display rate [Hz]
(``recording.scene_rate``). Its plots per axis are :mod:`teleop_mj.output.axes`.

Poses come from MuJoCo's own kinematics, never from a formula of ours: for each displayed sample k
(:func:`teleop_mj.output.scene.display_indices`, every ``round(1 / (rate dt))``-th sample) the part's
joint coordinates are written into a scratch ``MjData`` and ``mj_kinematics`` gives every body's world
pose ``(xpos[b], xquat[b])``; ``mj_collision`` on the same data gives the contacts. That loop runs over the
displayed samples only (50 per simulated second by default, not 1000), fills preallocated arrays, and
calls Rerun never: each body's poses then go out in one ``send_columns`` call, whatever the trace's length.

A part is either a whole model (master and slave as separate models, the usual case) or the bodies of a
shared model whose names start with ``<prefix>/`` (both devices in one model, names prefixed ``master/``
and ``slave/``); its joint trace holds the qpos entries of its own joints, in qpos order.

Entity tree (``docs/viewer.md``, "The articulated scene")::

    scene                          ViewCoordinates (z up), static
    scene/<prefix>                 Transform3D: the part's offset [m], static
    scene/<prefix>/<body>          Transform3D: the body's pose in its model's world frame; static for
                                   bodies welded to the world, else one row per displayed sample
    scene/<prefix>/<body>/<geom>   the geom's shape in the body frame (box, capsule, sphere, cylinder,
                                   ellipsoid, plane, mesh), static
    scene/<prefix>/<force>         Arrows3D: origin at the end-effector site (the slave's: at the contact
                                   point while in contact), vector = force [N] * force_scale [m/N]
    scene/<prefix>/contact         Points3D: the contact points (none while not in contact)

Everything under ``scene/<prefix>`` is in that part's model frame, so the offset places all of it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from teleop_mj.output.scene import GEOM_KINDS, Shape, display_indices

__all__ = ["FORCE_SCALE", "MAX_CONTACTS", "AXES", "CONTACT_GEOM", "Part", "Geom", "Layout", "Frames", "Resolved",
           "layout", "geoms", "frames", "force_vectors", "resolve", "send_static", "send_frames", "send_articulated",
           "eye", "run_parts"]

#: Length of a force arrow per newton [m/N] (the 1-DoF scene's: 30 N -> 0.15 m).
FORCE_SCALE = 0.005

#: Contact points kept per displayed sample (a sphere tip on a plane has one; a box face on a plane four).
MAX_CONTACTS = 8

#: The task-space axis names, in the order of the site's world position (x, y, z).
AXES = ("x", "y", "z")

#: The slave's geom that touches the environment (docs/devices.md; :mod:`teleop_mj.core.contact`'s tip).
CONTACT_GEOM = "ee_tip"

#: MuJoCo draws geom groups 0, 1 and 2 by default; higher groups are hidden helpers (as in its viewer).
_VISIBLE_GROUPS = 3

#: The geom types drawn: the 1-DoF scene's primitives, and the ellipsoids and meshes of articulated models.
_KINDS = {
    **GEOM_KINDS,
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


@dataclass(frozen=True, eq=False)
class Part:
    """One device in the scene.

    Attributes:
        prefix: its entity name under ``scene`` (``master``, ``slave``); in a shared model also the name
            prefix (``<prefix>/``) of its bodies, joints, sites and geoms.
        model: the compiled model.
        q: its joint trace, (T, nq_part) [rad or m], or the name of that signal in ``signals`` (``q_m``).
        offset: (3,) where the model's world origin stands in the scene [m].
        site: the end-effector site (the force arrow's origin), e.g. ``ee``; None: no arrow.
        force: the signal drawn as an arrow at the site, (T, d) or (T,) [N] along ``task``; None: none.
        task: the world axes the force's d columns are along (``master.task``: a subset of x, y, z).
        contact_geom: the geom whose contacts are drawn (the slave's ``ee_tip``); while it touches
            something the arrow starts at the contact point. None: no contact drawn.
        world_geoms: draw the world body's unprefixed geoms (floor, environment) under this part; None: the
            first part of its model does (a shared model's world is drawn once).
    """

    prefix: str
    model: mujoco.MjModel
    q: str | np.ndarray
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    site: str | None = None
    force: str | None = None
    task: tuple[str, ...] = AXES
    contact_geom: str | None = None
    world_geoms: bool | None = None


@dataclass(frozen=True)
class Geom:
    """One drawn geom, in its body's frame.

    Attributes:
        shape: kind, name, pose, size, colour (:class:`teleop_mj.output.scene.Shape`; ``kind`` also
            ``ellipsoid`` and ``mesh``; an infinite plane has the model's extent as its half-size).
        vertices: (V, 3) [m] a mesh's vertices in the body frame (the geom's pose applied); None otherwise.
        triangles: (F, 3) a mesh's vertex indices; None otherwise.
    """

    shape: Shape
    vertices: np.ndarray | None = None
    triangles: np.ndarray | None = None


@dataclass(frozen=True)
class Layout:
    """What of a part's model is drawn and how its trace maps to qpos (resolved once, before any frame).

    Attributes:
        bodies: (nb,) body ids drawn (those with a visible geom), in body order.
        names: their entity names (the body name without the part's prefix; ``body<id>`` if unnamed).
        moving: (nb,) bool, False for a body welded to the world (its pose never changes).
        qpos: (nq_part,) the qpos addresses the trace's columns are written to, in qpos order.
        site: the end-effector site id, or -1. contact_geom: the contact geom id, or -1.
        geoms: per drawn body, its geoms.
    """

    bodies: np.ndarray
    names: tuple[str, ...]
    moving: np.ndarray
    qpos: np.ndarray
    site: int
    contact_geom: int
    geoms: tuple[tuple[Geom, ...], ...] = field(repr=False)


@dataclass(frozen=True)
class Frames:
    """The poses of one part at the displayed samples (n of them).

    Attributes:
        idx: (n,) the trace's sample indices displayed.
        pos: (n, nb, 3) [m] each drawn body's world position (MuJoCo ``xpos``) in the model's frame.
        quat: (n, nb, 4) its orientation, MuJoCo's (w, x, y, z) (``xquat``).
        site: (n, 3) [m] the end-effector site's position (``site_xpos``), or None.
        contacts: (n, MAX_CONTACTS, 3) [m] the contact points of the contact geom (MuJoCo ``contact.pos``:
            midway between the two surfaces), the first ``count[i]`` of row i valid; or None.
        count: (n,) number of contacts with penetration (``contact.dist < 0``) at each sample; or None.
    """

    idx: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    site: np.ndarray | None
    contacts: np.ndarray | None
    count: np.ndarray | None

    def origins(self) -> np.ndarray | None:
        """(n, 3) [m] where the force arrow starts: the mean contact point while in contact, else the site."""
        if self.site is None:
            return None
        if self.count is None:
            return self.site
        out = self.site.copy()
        touching = self.count > 0
        if touching.any():
            k = np.arange(self.contacts.shape[1])[None, :] < self.count[:, None]  # (n, K) valid points
            sums = (self.contacts * k[:, :, None]).sum(axis=1)
            out[touching] = sums[touching] / self.count[touching, None]
        return out


def _name(model: mujoco.MjModel, obj: str, i: int) -> str:
    return getattr(model, obj)(i).name or f"{obj}{i}"


def _owned(name: str, prefix: str, shared: bool) -> bool:
    return not shared or name.startswith(prefix + "/")


def _local(name: str, prefix: str, shared: bool) -> str:
    return name[len(prefix) + 1:] if shared and name.startswith(prefix + "/") else name


def _find(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, prefix: str, shared: bool) -> int:
    for candidate in ((f"{prefix}/{name}", name) if shared else (name,)):
        i = mujoco.mj_name2id(model, obj, candidate)
        if i >= 0:
            return i
    kind = str(obj).split("_")[-1].lower()
    raise ValueError(f"scene part {prefix!r}: no {kind} {name!r} in the model")


def _colour(model: mujoco.MjModel, g: int) -> tuple[float, ...]:
    """A geom's colour: its material's where it has one (as MuJoCo renders it), else ``geom_rgba``."""
    mat = int(model.geom_matid[g])
    return tuple(float(c) for c in (model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]))


def _quat_matrix(quat) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def geoms(model: mujoco.MjModel, body: int) -> tuple[Geom, ...]:
    """The visible geoms of ``body`` (groups 0-2, alpha > 0, a kind the scene draws), in the body frame.

    An infinite plane (size 0) is drawn with MuJoCo's own rendered extent: ``max(stat.extent, 1)`` [m]
    half-size. A mesh's vertices (``mesh_vert``, in the mesh frame) are moved by the geom's pose into the
    body frame once, here.
    """
    out = []
    for g in np.flatnonzero(model.geom_bodyid == body):
        kind = _KINDS.get(int(model.geom_type[g]))
        rgba = _colour(model, g)
        if kind is None or model.geom_group[g] >= _VISIBLE_GROUPS or rgba[3] <= 0:
            continue
        size = tuple(float(s) for s in model.geom_size[g])
        if kind == "plane":
            extent = max(float(model.stat.extent), 1.0)
            size = (size[0] or extent, size[1] or extent, size[2])
        shape = Shape(name=_name(model, "geom", g), kind=kind, pos=tuple(float(x) for x in model.geom_pos[g]),
                      quat=tuple(float(x) for x in model.geom_quat[g]), size=size, rgba=rgba)
        vertices = triangles = None
        if kind == "mesh":
            m = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
            f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
            local = np.asarray(model.mesh_vert[v0:v0 + nv], dtype=float)
            vertices = local @ _quat_matrix(shape.quat).T + np.asarray(shape.pos)
            triangles = np.asarray(model.mesh_face[f0:f0 + nf], dtype=np.uint32)
        out.append(Geom(shape=shape, vertices=vertices, triangles=triangles))
    return tuple(out)


def _joint_qpos(model: mujoco.MjModel, j: int) -> range:
    width = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}.get(int(model.jnt_type[j]), 1)
    a = int(model.jnt_qposadr[j])
    return range(a, a + width)


def layout(part: Part, *, world_geoms: bool = True) -> Layout:
    """Resolve a part against its model: the bodies drawn, their geoms, the qpos its trace writes.

    The model is shared (several parts) when some body's name starts with ``<prefix>/``: the part then has
    those bodies, the world's geoms named ``<prefix>/...`` and the joints named so; otherwise it is the
    whole model.

    Args:
        world_geoms: also draw the world body's geoms that carry no prefix at all (of a shared model, only
            its first part does).

    Raises:
        ValueError: the site or contact geom is not in the model; a body has a name the scene uses itself.
    """
    model = part.model
    shared = any(_name(model, "body", b).startswith(part.prefix + "/") for b in range(model.nbody))
    bodies, names, moving, shapes = [], [], [], []
    for b in range(model.nbody):
        if b and not _owned(_name(model, "body", b), part.prefix, shared):
            continue
        own = [gm for gm in geoms(model, b) if b or _owned(gm.shape.name, part.prefix, shared)
               or (world_geoms and "/" not in gm.shape.name)]  # the world's: by name (the world has no prefix)
        if not own:
            continue
        bodies.append(b)
        names.append(_local(_name(model, "body", b), part.prefix, shared))
        moving.append(int(model.body_weldid[b]) != 0)
        shapes.append(tuple(replace(gm, shape=replace(gm.shape, name=_local(gm.shape.name, part.prefix, shared)))
                            for gm in own))
    if shared:
        qpos = [a for j in range(model.njnt) if _owned(_name(model, "joint", j), part.prefix, True)
                for a in _joint_qpos(model, j)]
    else:
        qpos = list(range(model.nq))
    for reserved in ("contact", part.force):
        if reserved in names:
            raise ValueError(f"scene part {part.prefix!r}: a body is named {reserved!r}, an entity the scene uses")
    site = _find(model, mujoco.mjtObj.mjOBJ_SITE, part.site, part.prefix, shared) if part.site else -1
    contact = (_find(model, mujoco.mjtObj.mjOBJ_GEOM, part.contact_geom, part.prefix, shared)
               if part.contact_geom else -1)
    return Layout(bodies=np.asarray(bodies, dtype=np.intp), names=tuple(names), moving=np.asarray(moving, bool),
                  qpos=np.asarray(sorted(qpos), dtype=np.intp), site=site, contact_geom=contact,
                  geoms=tuple(shapes))


def _trace(part: Part, signals: dict, lay: Layout) -> np.ndarray:
    q = np.asarray(signals[part.q] if isinstance(part.q, str) else part.q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2 or q.shape[1] != lay.qpos.size:
        raise ValueError(f"scene part {part.prefix!r}: joint trace of shape {q.shape}, expected (T, {lay.qpos.size})")
    return q


def frames(part: Part, q: np.ndarray, idx: np.ndarray, lay: Layout | None = None) -> Frames:
    """The part's body poses, end-effector site and contacts at the samples ``idx`` of its trace ``q``.

    One ``mj_kinematics`` (and, with a contact geom, one ``mj_collision``) per displayed sample on a scratch
    ``MjData`` (the other joints of a shared model stay at ``qpos0``); the outputs are allocated once.

    Args:
        q: (T, nq_part) joint trace [rad or m]. idx: (n,) sample indices to evaluate.
    """
    lay = lay or layout(part)
    model = part.model
    data = mujoco.MjData(model)
    qs = np.asarray(q, dtype=float)[idx]  # (n, nq_part): one gather, before the loop
    n, nb = idx.size, lay.bodies.size
    pos, quat = np.empty((n, nb, 3)), np.empty((n, nb, 4))
    site = np.empty((n, 3)) if lay.site >= 0 else None
    contacts = np.zeros((n, MAX_CONTACTS, 3)) if lay.contact_geom >= 0 else None
    count = np.zeros(n, dtype=np.intp) if lay.contact_geom >= 0 else None
    whole = lay.qpos.size == model.nq
    qpos, xpos, xquat = data.qpos, data.xpos, data.xquat
    for i in range(n):
        if whole:
            qpos[:] = qs[i]
        else:
            qpos[lay.qpos] = qs[i]
        mujoco.mj_kinematics(model, data)
        np.take(xpos, lay.bodies, axis=0, out=pos[i])
        np.take(xquat, lay.bodies, axis=0, out=quat[i])
        if site is not None:
            site[i] = data.site_xpos[lay.site]
        if contacts is not None:
            mujoco.mj_collision(model, data)
            if data.ncon:
                c = data.contact
                hit = np.flatnonzero(((c.geom[:, 0] == lay.contact_geom) | (c.geom[:, 1] == lay.contact_geom))
                                     & (c.dist < 0))[:MAX_CONTACTS]
                count[i] = hit.size
                contacts[i, :hit.size] = c.pos[hit]
    return Frames(idx=np.asarray(idx), pos=pos, quat=quat, site=site, contacts=contacts, count=count)


def force_vectors(force: np.ndarray, task: tuple[str, ...]) -> np.ndarray:
    """(T, 3) [N] world-frame force from a task-space force (T, d) (or (T,), d = 1) along the axes ``task``.

    The axes the task leaves out get 0 (a planar task space has no force along z).

    Raises:
        ValueError: an axis not in x, y, z, repeated, or d != len(task).
    """
    f = np.asarray(force, dtype=float)
    if f.ndim == 1:
        f = f[:, None]
    if len(set(task)) != len(task) or not set(task) <= set(AXES) or f.shape[1] != len(task):
        raise ValueError(f"force of shape {np.shape(force)} along task axes {list(task)}: expected a subset of "
                         f"{list(AXES)} with one column per axis")
    out = np.zeros((f.shape[0], 3))
    out[:, [AXES.index(a) for a in task]] = f
    return out


def _xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) -> Rerun (x, y, z, w), along the last axis."""
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _archetype(gm: Geom):
    import rerun as rr

    from teleop_mj.output.recording import _shape

    s = gm.shape
    colors = [tuple(int(round(255 * c)) for c in s.rgba)]
    solid = rr.components.FillMode.Solid
    if s.kind == "mesh":
        return rr.Mesh3D(vertex_positions=gm.vertices, triangle_indices=gm.triangles,
                         vertex_colors=np.repeat(colors, len(gm.vertices), axis=0))
    if s.kind == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[s.size], centers=[s.pos], quaternions=[tuple(_xyzw(np.asarray(s.quat)))],
                               colors=colors, fill_mode=solid)
    if s.kind == "sphere":  # recording._shape leaves a sphere's (symmetric) orientation out
        return rr.Ellipsoids3D(half_sizes=[(s.size[0],) * 3], centers=[s.pos], colors=colors, fill_mode=solid)
    return _shape(s)


def _part_colour(model: mujoco.MjModel, lay: Layout) -> tuple[int, int, int]:
    """The arrow's colour: that of the first geom of the body carrying the end-effector site."""
    body = int(model.site_bodyid[lay.site]) if lay.site >= 0 else -1
    for b, gms in zip(lay.bodies, lay.geoms):
        if b == body and gms:
            return tuple(int(round(255 * c)) for c in gms[0].shape.rgba[:3])
    return (128, 128, 128)


@dataclass(frozen=True, eq=False)
class Resolved:
    """A part checked against its model and the trace (:func:`resolve`): its layout, its joint trace
    (T, nq_part) and its force as world-frame vectors (T, 3) [N] (None: no arrow)."""

    part: Part
    layout: Layout
    q: np.ndarray
    force: np.ndarray | None


def resolve(parts, signals: dict) -> list[Resolved]:
    """Check every part against its model and the trace, before anything is sent.

    A part's force is drawn when it names one that the trace has and the part has a site.

    Raises:
        ValueError: prefixes repeat or hold '/', an offset is not a 3-vector, a trace does not fit its model
            or ``t``, a site or geom is missing.
    """
    t = np.asarray(signals["t"])
    prefixes = [p.prefix for p in parts]
    if len(set(prefixes)) != len(prefixes) or any(not p or "/" in p for p in prefixes):
        raise ValueError(f"scene parts: prefixes must be distinct names without '/' (got {prefixes})")
    seen: set[int] = set()
    out = []
    for part in parts:
        offset = np.asarray(part.offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"scene part {part.prefix!r}: offset {part.offset!r} is not a finite 3-vector [m]")
        world = id(part.model) not in seen if part.world_geoms is None else part.world_geoms
        lay = layout(part, world_geoms=world)  # a shared model's world geoms: drawn once
        seen.add(id(part.model))
        q = _trace(part, signals, lay)
        if q.shape[0] != t.size:
            raise ValueError(f"scene part {part.prefix!r}: joint trace has {q.shape[0]} samples, t has {t.size}")
        force = None
        if part.force is not None and part.force in signals and lay.site >= 0:
            force = force_vectors(signals[part.force], part.task)
            if force.shape[0] != t.size:
                raise ValueError(f"scene part {part.prefix!r}: {part.force} has {force.shape[0]} samples, "
                                 f"t has {t.size}")
        out.append(Resolved(part=part, layout=lay, q=q, force=force))
    return out


def send_static(rec, resolved: list[Resolved]) -> None:
    """The scene's static rows: view coordinates, each part's offset, every geom, the poses of the bodies
    welded to the world (at ``qpos0``), the arrows' and contact points' styling."""
    import rerun as rr

    rec.log("scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for r in resolved:
        part, lay = r.part, r.layout
        root = f"scene/{part.prefix}"
        rec.log(root, rr.Transform3D(translation=part.offset), static=True)
        rest = frames(part, part.model.qpos0[lay.qpos][None, :], np.zeros(1, dtype=np.intp), lay)
        for j, name in enumerate(lay.names):
            for gm in lay.geoms[j]:
                rec.log(f"{root}/{name}/{gm.shape.name}", _archetype(gm), static=True)
            if not lay.moving[j]:  # welded to the world: its pose at qpos0 is its pose
                rec.log(f"{root}/{name}", rr.Transform3D(translation=rest.pos[0, j],
                                                         quaternion=_xyzw(rest.quat[0, j])), static=True)
        if r.force is not None:
            rec.log(f"{root}/{part.force}", rr.Arrows3D.from_fields(colors=[_part_colour(part.model, lay)],
                                                                     radii=0.004, labels=[part.force]), static=True)
        if lay.contact_geom >= 0:
            rec.log(f"{root}/contact", rr.Points3D.from_fields(colors=[(220, 30, 30)], radii=0.006), static=True)


def send_frames(rec, resolved: list[Resolved], t: np.ndarray, idx: np.ndarray, *,
                force_scale: float = FORCE_SCALE) -> int:
    """The scene's rows at the samples ``idx`` of the trace: per part one ``send_columns`` per moving body
    (``Transform3D`` translation and quaternion), one for its arrow, one for its contact points.

    Sending the display indices of consecutive blocks (``display_indices(k1, dt, rate, start=k0)``) gives the
    same rows as one call over the whole trace. Returns ``idx.size``.
    """
    import rerun as rr

    from teleop_mj.output.recording import TIMELINE

    if idx.size == 0:
        return 0
    times = [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float)[idx])]
    for r in resolved:
        part, lay = r.part, r.layout
        root = f"scene/{part.prefix}"
        fr = frames(part, r.q, idx, lay)
        for j in np.flatnonzero(lay.moving):
            rec.send_columns(f"{root}/{lay.names[j]}", indexes=times,
                             columns=rr.Transform3D.columns(translation=fr.pos[:, j], quaternion=_xyzw(fr.quat[:, j])))
        if r.force is not None:
            rec.send_columns(f"{root}/{part.force}", indexes=times,
                             columns=rr.Arrows3D.columns(origins=fr.origins(), vectors=r.force[idx] * force_scale))
        if fr.count is not None:
            valid = np.arange(MAX_CONTACTS)[None, :] < fr.count[:, None]
            rec.send_columns(f"{root}/contact", indexes=times,
                             columns=rr.Points3D.columns(positions=fr.contacts[valid]).partition(fr.count))
    return int(idx.size)


def send_articulated(rec, parts, signals: dict, *, rate: float, force_scale: float = FORCE_SCALE) -> int:
    """Log the articulated scene of a finished trace: geometry once (static), body poses, force arrows and
    contact points at ``rate`` [Hz], one ``send_columns`` per entity (:func:`resolve`, :func:`send_static`,
    :func:`send_frames`).

    Args:
        rec: a Rerun recording stream.
        parts: the :class:`Part` of each device (master and slave).
        signals: the trace: ``t`` (T,) [s], the parts' joint traces when named, their forces (T, d) [N].
        rate: display rate [Hz] (> 0).
        force_scale: arrow length per newton [m/N].

    Returns:
        The number of displayed samples (rows per moving body).

    Raises:
        ValueError: a part's trace does not fit its model, a site or geom is missing, a prefix repeats
            (checked before anything is sent).
    """
    t = np.asarray(signals["t"], dtype=float)
    resolved = resolve(parts, signals)
    idx = display_indices(t.size, float(t[1] - t[0]), rate) if t.size >= 2 else np.arange(t.size)
    send_static(rec, resolved)
    return send_frames(rec, resolved, t, idx, force_scale=force_scale)


def eye(parts) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(camera position, look target) [m] of a 3D view that shows the parts side by side.

    The target is the centre of the parts' bounding spheres (``offset + stat.center``, radius
    ``stat.extent``, MuJoCo's own); the camera looks across the line from the first part to the last
    (horizontally perpendicular to it, so the first part is on the left), from above, at 2.5 radii. One
    part, or parts stacked vertically: from the front (-y).
    """
    centres = np.array([np.asarray(p.offset, dtype=float) + p.model.stat.center for p in parts])
    centre = centres.mean(axis=0)
    radius = max(float(np.linalg.norm(c - centre)) + float(p.model.stat.extent) for c, p in zip(centres, parts))
    spread = (centres[-1] - centres[0])[:2]
    norm = float(np.linalg.norm(spread))
    across = np.array([spread[1], -spread[0]]) / norm if norm > 1e-9 else np.array([0.0, -1.0])
    position = centre + radius * np.array([2.2 * across[0], 2.2 * across[1], 1.2])
    return tuple(float(x) for x in position), tuple(float(x) for x in centre)


def _reach(model: mujoco.MjModel, prefix: str) -> float:
    """[m] the largest distance from the world origin of a body of ``prefix`` or of its geoms' extents, at
    ``qpos0`` (MuJoCo's ``xpos`` and ``geom_rbound``): a sphere about the device's base that holds it."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    own = [g for g in range(model.ngeom) if _name(model, "body", int(model.geom_bodyid[g])).startswith(prefix)]
    if not own:
        return 0.0
    return float(max(np.linalg.norm(data.geom_xpos[g]) + model.geom_rbound[g] for g in own))


def run_parts(model: mujoco.MjModel, experiment) -> list[Part]:
    """The parts of a run of MJCF devices, from its compiled model (``core.task_space.build_model``: both
    devices under the prefixes ``master/`` and ``slave/``, each at the world origin).

    The slave stays where the model has it, with the world's geoms (the environment's plane or box is in
    the slave's frame); the master is drawn beside it, shifted along -y by its reach plus half the slave's
    and 0.1 m (:func:`_reach`), so that the two bases never overlap. A position task draws ``f_h`` at the
    master's end-effector site and ``f_e`` at the slave's (at the contact point while ``ee_tip`` touches);
    a ``task: joints`` force is in joint space and gets no arrow. The slave's ``ee_tip`` contacts are drawn
    when the model has that geom.

    Args:
        model: the run's combined model. experiment: its resolved config (``end_effector``, ``task``).
    """
    sides = {"master": ("q_m", "f_h"), "slave": ("q_s", "f_e")}
    out = {}
    for side, (q, force) in sides.items():
        dev = getattr(experiment, side)
        position = dev.task != "joints"
        contact = None
        if side == "slave" and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"slave/{CONTACT_GEOM}") >= 0:
            contact = CONTACT_GEOM
        out[side] = dict(prefix=side, model=model, q=q, site=dev.end_effector if position else None,
                         force=force if position else None, task=tuple(dev.task) if position else AXES,
                         contact_geom=contact)
    gap = _reach(model, "master/") + 0.5 * _reach(model, "slave/") + 0.1
    return [Part(**out["master"], offset=(0.0, -gap, 0.0), world_geoms=False),
            Part(**out["slave"], world_geoms=True)]
