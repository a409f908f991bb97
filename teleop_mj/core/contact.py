"""The environment as geometric contact: a static plane or box touched by the slave's ``ee_tip`` sphere.

Force law (docs/devices.md, "The contact force"): the normal force is exactly

    f_n = max(0, Ke * p + Be * dp/dt)        p = penetration depth [m] (MuJoCo's -dist), dp/dt its rate

with ``Ke = environment.stiffness`` [N/m] and ``Be = environment.damping`` [N s/m], as the 1-DoF wall
(:func:`teleop_mj.core.plant.set_wall`). The contact is an explicit ``<pair>`` (tip, environment geom) with
its own ``solref`` and ``solimp``. MuJoCo's constraint force for one soft constraint row is

    f = (aref - J qacc_smooth) / (A + R),     aref = -b v - k i r,   R = (1 - i) / i * diagA,

with ``i`` the impedance (``solimp``), ``r`` the constraint position (dist), ``v = J qvel`` and, for a
negative ("direct") ``solref = (-k', -b')``, ``k = k' / i_max^2`` and ``b = b' / i_max``. A constant tiny
impedance ``i = 1e-4`` (MuJoCo's minimum) and ``solref = (-Ke w, -Be w)`` with ``w = diagA`` give

    f = ((Ke p + Be dp/dt) w - i J qacc_smooth) / (i A + (1 - i) w)  =  Ke p + Be dp/dt  + O(i).

``diagA`` is MuJoCo's approximate diagonal of the constraint inertia for that row (``efc_diagA``): for a
contact it is ``body_invweight0[b1, 0] + body_invweight0[b2, 0]`` (translational inverse weights of the
two bodies, computed once at ``qpos0``) for the normal row (frictionless or elliptic cone), a model
constant, so the law holds in every configuration although the true ``A = J M^-1 J^T`` changes with it
(it only enters at O(i): ~1e-4 relative). :func:`contact_weight` reads it; the exact diagonal
(``mjENBL_DIAGEXACT``) would make it configuration-dependent and is switched off.

Friction (``environment.friction`` = mu): ``condim 3`` with an elliptic cone. Inside the cone the normal
and tangential rows are separate, so the normal law above is unchanged; the tangential rows are made
nearly hard (``impratio`` 1e8, set with or without friction so that worlds share options: their R is
diagA / 1e4) and their reference acceleration is a deadbeat
damper (``solreffriction = (0, -i_max / dt)``: the tangential velocity is cancelled in one step), so a
tangential push below mu f_n holds the tip (measured creep ~1e-7 m/s). Beyond the cone it
slides. Without friction the contact is ``condim 1``.

The force the slave applies to the environment, ``f_e``, is MuJoCo's ``contact`` sensor of the pair (data
``force``, reduce ``netforce``): a world-frame 3-vector read from ``sensordata`` (:func:`force_sensor`),
pointing into the environment (pushing into a plane of normal n gives ``f_e . n = -f_n``).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop_mj.config import EnvironmentConfig
from teleop_mj.config.schema import GEOMETRIC_ENVIRONMENTS

__all__ = ["CONTACT_SOLIMP", "FRICTION_IMPRATIO", "ForceSensor", "add_environment", "set_contact",
           "contact_weight", "force_sensor", "plane_quat", "penetration", "tip_penetration"]

#: Constant, tiny impedance (MuJoCo's minimum 1e-4), the 1-DoF wall's: the normal force then follows
#: solref's stiffness and damping.
CONTACT_SOLIMP = (1e-4, 1e-4, 1e-3, 0.5, 2.0)
#: Ratio of frictional to normal impedance of the elliptic cone: tangential rows nearly hard.
FRICTION_IMPRATIO = 1e8
#: Half-extent of the plane geom as drawn [m] (its collision is infinite).
_PLANE_DRAWN = 0.5


@dataclass(frozen=True)
class ForceSensor:
    """Where ``f_e`` is in ``MjData.sensordata``.

    Attributes:
        adr: address of the first entry; ``sensordata[adr:adr + 3]`` is f_e = (fx, fy, fz) [N].
        dim: 3.
        frame: ``"world"``: the vector is in the world frame, no rotation needed.
    """

    adr: int
    dim: int = 3
    frame: str = "world"


def plane_quat(normal) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the smallest rotation taking +z (a plane geom's normal) to ``normal``."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:  # parallel: identity, or half a turn about x
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / s])


def add_environment(spec: mujoco.MjSpec, env: EnvironmentConfig, *, tip: str = "ee_tip",
                    name: str = "environment", sensor: str = "f_e") -> None:
    """Add the environment to the spec of a slave device: its static geom, the contact pair with ``tip``
    and the force sensor.

    The geom ``name`` (a plane through ``env.position`` with normal ``env.normal``, or a box) is a child
    of the world with ``contype = conaffinity = 0``, so it touches nothing by MuJoCo's bitmask filter:
    the only contact is the explicit pair ``name`` (``tip``, ``name``). The pair's ``solref`` is set on
    the compiled model by :func:`set_contact`, which must follow ``spec.compile()``. The sensor ``sensor``
    is the pair's net contact force, world frame (:func:`force_sensor`).

    Args:
        spec: the slave's spec (:func:`teleop_mj.core.devices.load_spec`), changed in place.
        env: a ``plane`` or ``box`` environment.
        tip: the slave's contact geom; name: the environment geom's and the pair's name; sensor: the
            sensor's name.
    """
    if env.type not in GEOMETRIC_ENVIRONMENTS:
        raise ValueError(f"add_environment: environment.type {env.type} is not geometry")
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.pos = list(env.position)
    geom.contype = geom.conaffinity = 0
    geom.rgba = [0.55, 0.6, 0.65, 0.6]
    if env.type == "plane":
        geom.type = mujoco.mjtGeom.mjGEOM_PLANE
        geom.size = [_PLANE_DRAWN, _PLANE_DRAWN, 0.02]
        geom.quat = list(plane_quat(env.normal))
    else:
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(env.size)
        geom.quat = list(env.quat or (1.0, 0.0, 0.0, 0.0))
    pair = spec.add_pair()
    pair.name = name
    pair.geomname1, pair.geomname2 = tip, name
    pair.margin = pair.gap = 0.0
    pair.solimp = list(CONTACT_SOLIMP)
    if env.friction is None:
        pair.condim = 1
    else:
        pair.condim = 3
        pair.friction = [env.friction, env.friction, 0.0, 0.0, 0.0]
    # Set with or without friction (a frictionless condim-1 contact ignores both): worlds of one model,
    # some with friction and some without, then share their options.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = FRICTION_IMPRATIO
    # The force law needs MuJoCo's constant (qpos0) diagonal, not the exact configuration-dependent one.
    spec.option.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_DIAGEXACT)
    s = spec.add_sensor()
    s.name = sensor
    s.type = mujoco.mjtSensor.mjSENS_CONTACT
    s.objtype, s.objname = mujoco.mjtObj.mjOBJ_GEOM, tip
    s.reftype, s.refname = mujoco.mjtObj.mjOBJ_GEOM, name
    # data = force (bit mjCONDATA_FORCE), reduce = netforce (3), one contact's worth of output.
    s.intprm[:3] = [1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE), 3, 1]


def contact_weight(model: mujoco.MjModel, pair: str = "environment") -> float:
    """MuJoCo's ``diagA`` of the normal row of a contact of ``pair`` [1/kg]: the sum of the translational
    ``body_invweight0`` of the two geoms' bodies (the world's is 0)."""
    pid = model.pair(pair).id
    b1 = model.geom_bodyid[model.pair_geom1[pid]]
    b2 = model.geom_bodyid[model.pair_geom2[pid]]
    return float(model.body_invweight0[b1, 0] + model.body_invweight0[b2, 0])


def set_contact(model: mujoco.MjModel, env: EnvironmentConfig, *, pair: str = "environment") -> None:
    """Make the pair's normal force ``env.stiffness * p + env.damping * dp/dt`` (clamped >= 0) exactly:
    ``solref = (-Ke w, -Be w)`` with ``w`` = :func:`contact_weight`, and with friction the deadbeat
    tangential damper ``solreffriction = (0, -i / dt)``. Call on the compiled model, after any change of
    masses (``body_invweight0`` follows them only through ``mj_setConst``)."""
    pid = model.pair(pair).id
    w = contact_weight(model, pair)
    model.pair_solref[pid] = (-env.stiffness * w, -env.damping * w)
    model.pair_solimp[pid] = CONTACT_SOLIMP
    if env.friction is not None:
        model.pair_solreffriction[pid] = (0.0, -CONTACT_SOLIMP[1] / model.opt.timestep)


def force_sensor(model: mujoco.MjModel, sensor: str = "f_e") -> ForceSensor:
    """The ``sensordata`` layout of the environment force sensor added by :func:`add_environment`."""
    sid = model.sensor(sensor).id
    if model.sensor_type[sid] != mujoco.mjtSensor.mjSENS_CONTACT or model.sensor_dim[sid] != 3:
        raise ValueError(f"force_sensor: {sensor!r} is not the environment's contact force sensor")
    return ForceSensor(adr=int(model.sensor_adr[sid]))


def penetration(env: EnvironmentConfig, centre: np.ndarray, radius: float) -> np.ndarray:
    """Penetration depth [m] of a sphere of ``radius`` centred at ``centre`` (shape (..., 3), world frame)
    into the environment: ``radius - signed distance of the centre to the surface``; > 0 in contact.

    Independent of MuJoCo's collision code (closed forms): a plane's ``(c - position) . normal``; a box's
    signed distance in its frame, ``|max(q, 0)| + min(max_i q_i, 0)`` with ``q = |R^T (c - position)| - size``.
    """
    c = np.asarray(centre, dtype=float) - np.asarray(env.position)
    if env.type == "plane":
        return radius - c @ np.asarray(env.normal)
    if env.type != "box":
        raise ValueError(f"penetration: environment.type {env.type} is not geometry")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(env.quat or (1.0, 0.0, 0.0, 0.0), dtype=float))
    q = np.abs(c @ rot.reshape(3, 3)) - np.asarray(env.size)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return radius - (outside + np.minimum(np.max(q, axis=-1), 0.0))


def tip_penetration(env: EnvironmentConfig, slave_model: str, q_s: np.ndarray, *, tip: str = "ee_tip",
                    key: str = "slave.model") -> np.ndarray:
    """Penetration depth [m] of the slave's tip sphere into the environment at each recorded pose.

    Independent of the run's contact solver: the tip's centre from MuJoCo's forward kinematics of the slave
    file alone (``mj_kinematics`` at each row of ``q_s``), then :func:`penetration`'s closed form.

    Args:
        env: a ``plane`` or ``box`` environment; slave_model: the slave's MJCF (``slave.model``).
        q_s: (n, n_joints) joint positions of the slave, dof order (the recorded ``q_s``).

    Returns:
        (n,) penetration depth, > 0 in contact.
    """
    from teleop_mj.config.task import load_spec

    spec, _ = load_spec(slave_model, end_effector=None, tip=tip, key=key)
    model = spec.compile()
    data = mujoco.MjData(model)
    gid = model.geom(tip).id
    centres = np.empty((len(q_s), 3))
    for k, q in enumerate(np.asarray(q_s, dtype=float)):  # once per run (metrics), not per step
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        centres[k] = data.geom_xpos[gid]
    return penetration(env, centres, float(model.geom_size[gid, 0]))
