"""The 3D scene of a run: the MuJoCo geometry of master, slave and wall, and where it is over time.

Read from the compiled model (``model.geom_*``, ``model.body_*``, ``model.jnt_*``), never written by hand:
each body is a set of shapes in its own frame, placed in the world at its position for q = 0 and moved
along its slide joint's world axis by the joint coordinate, whose name is the trace signal (``x_m``,
``x_s``)::

    p_body(t) = p_body(q = 0) + axis_world * q(t)        [m]

The display rate is decoupled from the physics: :func:`display_indices` picks the samples of a trace at
about ``rate`` Hz (every ``round(1 / (rate dt))``-th sample), so a 1 kHz run shown at 50 Hz sends 20 times
fewer transforms. Nothing here depends on Rerun (see :mod:`teleop_mj.output.recording` for the logging).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["Shape", "Body", "Scene", "FORCES", "GEOM_KINDS", "from_model", "from_experiment", "display_indices",
           "display_stride"]

#: Joint (trace signal) -> the force drawn as an arrow on that body: the operator's hand on the master,
#: the slave's push on the wall (both along +x, [N]).
FORCES = {"x_m": "f_h", "x_s": "f_e"}

#: MuJoCo geom type -> the primitive shape drawn for it.
GEOM_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
}


@dataclass(frozen=True)
class Shape:
    """One geom, in its body's frame.

    Attributes:
        name: geom name (entity name). kind: box | capsule | sphere | cylinder | plane.
        pos: (3,) centre in the body frame [m]. quat: (4,) orientation in the body frame, MuJoCo's (w, x, y, z).
        size: (3,) MuJoCo ``geom_size`` [m]: box/plane half-sizes; capsule/cylinder (radius, half-length);
            sphere (radius). rgba: (4,) colour in [0, 1].
    """

    name: str
    kind: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]

    @property
    def top(self) -> float:
        """Highest point above the body origin [m], for placing labels and arrows (axis-aligned estimate)."""
        half = {"box": self.size[2], "plane": 0.0, "sphere": self.size[0]}.get(self.kind, self.size[1] + self.size[0])
        return self.pos[2] + half


@dataclass(frozen=True)
class Body:
    """A rigid body of the scene.

    Attributes:
        name: body name (entity name). pos: (3,) world position at q = 0 [m]. quat: (4,) world orientation (w, x, y, z).
        joint: name of its slide joint (the trace signal that moves it), None for a fixed body.
        axis: (3,) world direction of that joint (unit), None for a fixed body.
        shapes: its geoms.
    """

    name: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    joint: str | None
    axis: tuple[float, float, float] | None
    shapes: tuple[Shape, ...]

    def positions(self, q: np.ndarray) -> np.ndarray:
        """World positions (n, 3) [m] of the body for joint coordinates ``q`` (n,) [m]."""
        q = np.asarray(q, dtype=float)
        if self.axis is None:
            return np.broadcast_to(np.asarray(self.pos), (q.size, 3)).copy()
        return np.asarray(self.pos)[None, :] + q[:, None] * np.asarray(self.axis)[None, :]


@dataclass(frozen=True)
class Scene:
    """Every body that has at least one drawable geom (the world's own geoms under ``world``)."""

    bodies: tuple[Body, ...]

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"scene: no body {name!r} (have {[b.name for b in self.bodies]})")


def _t(a) -> tuple[float, ...]:
    return tuple(float(x) for x in a)


def from_model(model: mujoco.MjModel) -> Scene:
    """The scene of a compiled model. Bodies with one slide joint move; other joints are not supported.

    Raises:
        ValueError: a body has a joint that is not a single slide joint (the trace holds only x_m, x_s).
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # qpos0: the bodies' world poses at q = 0
    bodies = []
    for b in range(model.nbody):
        shapes = []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or int(model.geom_type[g]) not in GEOM_KINDS:
                continue
            shapes.append(Shape(
                name=model.geom(g).name or f"geom{g}",
                kind=GEOM_KINDS[int(model.geom_type[g])],
                pos=_t(model.geom_pos[g]), quat=_t(model.geom_quat[g]),
                size=_t(model.geom_size[g]), rgba=_t(model.geom_rgba[g]),
            ))
        if not shapes:
            continue
        joint = axis = None
        njnt = int(model.body_jntnum[b])
        if njnt:
            j = int(model.body_jntadr[b])
            if njnt != 1 or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_SLIDE:
                raise ValueError(f"scene: body {model.body(b).name!r} has a joint that is not one slide joint")
            joint = model.joint(j).name
            axis = _t(data.xmat[b].reshape(3, 3) @ model.jnt_axis[j])
        bodies.append(Body(name=model.body(b).name or f"body{b}", pos=_t(data.xpos[b]), quat=_t(data.xquat[b]),
                           joint=joint, axis=axis, shapes=tuple(shapes)))
    return Scene(bodies=tuple(bodies))


def from_experiment(experiment) -> Scene:
    """The scene of an experiment's plant (wall placed at ``environment.position``, none in free motion)."""
    from teleop_mj.core.plant import build_model

    return from_model(build_model(experiment))


def display_stride(dt: float, rate: float) -> int:
    """Samples between two displayed frames: ``max(1, round(1 / (rate dt)))``.

    Args:
        dt: sample time of the trace [s]. rate: display rate [Hz], > 0.
    """
    if rate <= 0 or dt <= 0:
        raise ValueError(f"display_stride: rate and dt must be > 0 (got rate={rate}, dt={dt})")
    return max(1, int(round(1.0 / (rate * dt))))


def display_indices(n: int, dt: float, rate: float, *, start: int = 0) -> np.ndarray:
    """Sample indices in ``[start, n)`` that fall on the display grid (multiples of the stride).

    Streaming a run block by block with consecutive ``start`` values yields the same frames as one call
    over the whole trace.
    """
    stride = display_stride(dt, rate)
    first = -(-start // stride) * stride
    return np.arange(first, n, stride)
