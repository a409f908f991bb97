"""Articulated devices: the shipped MJCF models, and loading and checking any device MJCF.

A device is an MJCF file with a fixed base, named hinge or slide joints, and a site at its end effector
(``ee`` in the shipped models); a slave also carries the collision geom that touches the environment
(``ee_tip``, a small sphere centred on ``ee``: :mod:`teleop_mj.core.contact`). The engine adds its own
actuators and sensors through :class:`mujoco.MjSpec`, so a device brings none: :func:`load_spec` removes
any it has and says which (``Device.removed``). The shipped models, their parameters and sources:
docs/devices.md.

Gravity: the shipped models have MuJoCo's ``gravity="0 0 -9.81"`` and no compensation in the file (loaded
alone, an arm sags as a real one would). :func:`compensate_gravity` sets MuJoCo's body ``gravcomp`` to 1 on
every moving body, which adds ``qfrc_gravcomp = -(sum_b J_b^T m_b g)`` to the passive forces: the exact
gravity torque of the configuration, every step, at no Python cost.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.config.shipped import models_dir
from teleop_mj.errors import ConfigError

__all__ = ["DEVICES_DIR", "SHIPPED", "Device", "device_path", "load_spec", "check_model", "compensate_gravity"]

#: The shipped device models (``models/devices/``).
DEVICES_DIR = models_dir() / "devices"

#: Shipped name -> role. A name may be given instead of a path (:func:`device_path`).
SHIPPED = {
    "planar2_master": "master",
    "planar2_slave": "slave",
    "phantom3": "master",
    "panda7": "slave",
}

_JOINTS = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}


@dataclass(frozen=True)
class Device:
    """What the engine needs to know of a checked device model.

    Attributes:
        path: the MJCF file.
        joints: joint names in dof order (each a hinge or slide joint, one dof each).
        end_effector: the end-effector site's name.
        tip: the collision geom touching the environment, or None (a master).
        moving_mass: total mass of the bodies that move (not welded to the world) [kg].
        home: the start pose [rad or m per joint]: keyframe ``home`` if the file has one, else ``qpos0``.
        removed: ``"actuator NAME"`` / ``"sensor NAME"`` entries :func:`load_spec` took out of the file.
    """

    path: Path
    joints: tuple[str, ...]
    end_effector: str
    tip: str | None
    moving_mass: float
    home: tuple[float, ...] = ()
    removed: tuple[str, ...] = ()


def device_path(model: str | Path, *, key: str = "model") -> Path:
    """The MJCF file of ``model``: a shipped name (``panda7``), else a path that must exist.

    Raises:
        ConfigError: naming ``key`` and the value when there is no such file.
    """
    if isinstance(model, str) and model in SHIPPED:
        return DEVICES_DIR / f"{model}.xml"
    path = Path(model)
    if not path.is_file():
        names = ", ".join(SHIPPED)
        raise ConfigError(f"{key}: no such MJCF file or shipped device (got {str(model)!r}; shipped: {names})")
    return path


def load_spec(model: str | Path, *, end_effector: str = "ee", tip: str | None = None,
              key: str = "model") -> tuple[mujoco.MjSpec, Device]:
    """Parse a device MJCF into an (uncompiled) spec without actuators and sensors, and check it.

    Args:
        model: a shipped name or an MJCF path (:func:`device_path`).
        end_effector: the site at the end effector.
        tip: the collision geom of a slave (``ee_tip``), None for a master.
        key: the config key named in error messages (``slave.model``).

    Returns:
        The spec (the caller adds actuators, sensors, the environment) and the checked :class:`Device`.

    Raises:
        ConfigError: one line naming ``key``, the file and what is wrong (:func:`check_model`).
    """
    path = device_path(model, key=key)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{key}: MuJoCo cannot load {path} ({first})") from None
    removed = [f"actuator {a.name or '#%d' % i}" for i, a in enumerate(spec.actuators)]
    removed += [f"sensor {s.name or '#%d' % i}" for i, s in enumerate(spec.sensors)]
    for element in list(spec.actuators) + list(spec.sensors):
        spec.delete(element)
    try:
        compiled = spec.compile()
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{key}: MuJoCo cannot compile {path} ({first})") from None
    device = check_model(compiled, path=path, end_effector=end_effector, tip=tip, key=key)
    return spec, Device(**{**device.__dict__, "removed": tuple(removed)})


def check_model(model: mujoco.MjModel, *, path: Path, end_effector: str = "ee", tip: str | None = None,
                key: str = "model") -> Device:
    """Check that a compiled model is a device: a fixed base, named 1-dof joints, the end-effector site
    and (for a slave) the tip geom.

    Raises:
        ConfigError: one line naming ``key``, the file and the first thing that is wrong.
    """
    def refuse(what: str) -> ConfigError:
        return ConfigError(f"{key}: {path.name} {what}")

    if model.njnt == 0:
        raise refuse("has no joints (a device needs at least one hinge or slide joint)")
    joints = []
    for j in range(model.njnt):
        kind = _JOINTS.get(int(model.jnt_type[j]))
        name = model.joint(j).name
        if kind is None:
            raise refuse(f"has a free or ball joint ({name or '#%d' % j}): a device has a fixed base and "
                         "hinge or slide joints")
        if not name:
            raise refuse(f"has an unnamed joint (#{j}): every joint needs a name")
        joints.append(name)
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, end_effector) < 0:
        raise refuse(f"has no site {end_effector!r} (the end effector)")
    if tip is not None:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, tip)
        if gid < 0:
            raise refuse(f"has no geom {tip!r} (the slave's contact geom at the end effector)")
        if model.geom_bodyid[gid] == 0 or model.body_weldid[model.geom_bodyid[gid]] == 0:
            raise refuse(f"geom {tip!r} does not move with the device")
    moving = model.body_weldid != 0
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    home = model.key_qpos[key] if key >= 0 else model.qpos0
    return Device(path=Path(path), joints=tuple(joints), end_effector=end_effector, tip=tip,
                  moving_mass=float(np.sum(model.body_mass[moving])), home=tuple(float(q) for q in home))


def compensate_gravity(spec: mujoco.MjSpec) -> None:
    """Compensate gravity exactly: ``gravcomp = 1`` on every body of ``spec`` (the world has no mass).

    MuJoCo then applies ``-m_b g`` at each body's centre of mass as a passive force (``qfrc_gravcomp``,
    part of ``qfrc_passive``), so a device at rest stays at rest under gravity.
    """
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
