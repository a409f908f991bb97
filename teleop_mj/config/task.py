"""Device MJCF files and the task space a config describes: which MJCF a device is, its joints, sites and
contact geom, and the number of task axes d, checked before any work starts.

This is the one loader of device files (the config checks and the engine's build,
:mod:`teleop_mj.core.task_space`, both read a device through it; :mod:`teleop_mj.core.devices` re-exports
it with the gravity compensation). A device is an MJCF file with a fixed base, named hinge or slide
joints, and a site at its end effector (``ee`` in the shipped models); a slave that touches a geometric
environment also carries the collision geom ``ee_tip`` (:mod:`teleop_mj.core.contact`). The engine adds
its own actuators and sensors, so a device brings none: :func:`load_spec` removes any it has and says
which (``Device.removed``).

A device with ``model`` is articulated (an MJCF file); without it, the 1-DoF slide of the shipped scene
(d = 1, today's scene bit for bit). The model path rule (:func:`model_path`): a shipped device's name
(``panda7``, :data:`SHIPPED`); an absolute path; else relative to the config file that names it (resolved
when the file is loaded, as ``channel.jitter.file``); else relative to the shipped ``models/`` folder
(``devices/phantom3.xml``); else relative to the working folder.

``task`` is a list of world position axes of the ``end_effector`` site (a subset of ``[x, y, z]``, in that
order of appearance) or ``joints`` (every hinge/slide joint of the model, in model order). Both devices
must have the same number of axes d. Only hinge and slide joints are supported (a ball or free joint is
refused). A file is parsed and compiled once per path and modification time (:func:`device_info`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from teleop_mj.errors import ConfigError

__all__ = ["AXES", "SHIPPED", "TIP", "DeviceInfo", "Device", "devices_dir", "model_path", "device_path",
           "device_info", "load_spec", "check_model", "task_axes", "axis_labels", "articulated",
           "check_devices", "check_axes"]

#: The position axes a task may name, and their index in the world frame.
AXES = {"x": 0, "y": 1, "z": 2}

#: The shipped device models (``models/devices/<name>.xml``), name -> role. A name may be given instead of
#: a path.
SHIPPED = {
    "planar2_master": "master",
    "planar2_slave": "slave",
    "phantom3": "master",
    "panda7": "slave",
}

#: The slave's collision geom that touches a geometric environment.
TIP = "ee_tip"


def devices_dir() -> Path:
    """The shipped device models' folder (``models/devices``)."""
    from teleop_mj.config.shipped import models_dir

    return models_dir() / "devices"


@dataclass(frozen=True)
class DeviceInfo:
    """What a checked device file is, before any config applies to it.

    Attributes:
        path: the resolved file; joints: its hinge/slide joint names (dof order); sites: its site names;
        geoms: its named geoms; gravity: the model's ``<option gravity>`` [m/s^2];
        moving_mass: total mass of the bodies that move (not welded to the world) [kg];
        home: the start pose [rad or m per joint]: keyframe ``home`` if the file has one, else ``qpos0``;
        removed: ``"actuator NAME"`` / ``"sensor NAME"`` entries the loader takes out of the file.
    """

    path: Path
    joints: tuple[str, ...]
    sites: tuple[str, ...]
    gravity: tuple[float, float, float]
    geoms: tuple[str, ...] = ()
    moving_mass: float = 0.0
    home: tuple[float, ...] = ()
    removed: tuple[str, ...] = ()


@dataclass(frozen=True)
class Device:
    """A device file checked for a role (:func:`load_spec`).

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


def model_path(model: str | Path) -> Path:
    """The MJCF file ``model`` names (see the module docstring for the rule); it may not exist."""
    from teleop_mj.config.shipped import models_dir

    if isinstance(model, str) and model in SHIPPED:
        return devices_dir() / f"{model}.xml"
    p = Path(model)
    if p.is_absolute():
        return p
    shipped = models_dir() / p
    return shipped if shipped.is_file() or not p.is_file() else p


def device_path(model: str | Path, *, key: str = "model") -> Path:
    """The MJCF file of ``model`` (:func:`model_path`), which must exist.

    Raises:
        ConfigError: naming ``key`` and the value when there is no such file.
    """
    path = model_path(model)
    if not path.is_file():
        names = ", ".join(SHIPPED)
        raise ConfigError(f"{key}: no such MJCF file or shipped device (got {str(model)!r}; shipped: {names}; "
                          f"a path is absolute, relative to the config file, or to the shipped models folder)")
    return path


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def check_model(model, *, path: Path, end_effector: str | None = "ee", tip: str | None = None,
                key: str = "model") -> Device:
    """Check that a compiled model is a device: a fixed base, named 1-dof joints, the end-effector site
    (``end_effector``; None: not checked, a ``task: joints`` device) and (for a slave in contact) the
    ``tip`` geom that moves with it.

    Raises:
        ConfigError: one line naming ``key``, the file and the first thing that is wrong.
    """
    import mujoco
    import numpy as np

    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}

    def refuse(what: str) -> ConfigError:
        return ConfigError(f"{key}: {Path(path).name} {what}")

    if model.njnt == 0:
        raise refuse("has no joints (a device needs at least one hinge or slide joint)")
    joints = []
    for j in range(model.njnt):
        name = model.joint(j).name
        if int(model.jnt_type[j]) not in kinds:
            raise refuse(f"has a free or ball joint ({name or '#%d' % j}): a device has a fixed base and "
                         "hinge or slide joints")
        if not name:
            raise refuse(f"has an unnamed joint (#{j}): every joint needs a name")
        joints.append(name)
    if end_effector is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, end_effector) < 0:
        sites = ", ".join(model.site(s).name for s in range(model.nsite)) or "none"
        raise refuse(f"has no site {end_effector!r} (the end effector; sites: {sites})")
    if tip is not None:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, tip)
        if gid < 0:
            raise refuse(f"has no geom {tip!r} (the slave's contact geom at the end effector)")
        if model.geom_bodyid[gid] == 0 or model.body_weldid[model.geom_bodyid[gid]] == 0:
            raise refuse(f"geom {tip!r} does not move with the device")
    moving = model.body_weldid != 0
    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    home = model.key_qpos[k] if k >= 0 else model.qpos0
    return Device(path=Path(path), joints=tuple(joints), end_effector=end_effector, tip=tip,
                  moving_mass=float(np.sum(model.body_mass[moving])), home=tuple(float(q) for q in home))


def _bare_spec(path: Path, key: str):
    """The file's spec without actuators and sensors, and what was removed."""
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - MuJoCo's parser raises ValueError or its own errors
        raise ConfigError(f"{key}: MuJoCo cannot load {path} ({_first_line(exc)})") from None
    removed = [f"actuator {a.name or '#%d' % i}" for i, a in enumerate(spec.actuators)]
    removed += [f"sensor {s.name or '#%d' % i}" for i, s in enumerate(spec.sensors)]
    for element in list(spec.actuators) + list(spec.sensors):
        spec.delete(element)
    return spec, tuple(removed)


@lru_cache(maxsize=64)
def _read(path: str, mtime: float, key: str) -> DeviceInfo:
    spec, removed = _bare_spec(Path(path), key)
    try:
        model = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise ConfigError(f"{key}: MuJoCo cannot compile {path} ({_first_line(exc)})") from None
    dev = check_model(model, path=Path(path), end_effector=None, key=key)
    geoms = tuple(n for n in (model.geom(g).name for g in range(model.ngeom)) if n)
    return DeviceInfo(Path(path), dev.joints, tuple(model.site(s).name for s in range(model.nsite)),
                      tuple(float(g) for g in model.opt.gravity), geoms=geoms, moving_mass=dev.moving_mass,
                      home=dev.home, removed=removed)


def device_info(model: str | Path, *, key: str) -> DeviceInfo:
    """The checked device file ``model`` (``key``: its config key, e.g. ``master.model``, for the messages);
    cached per file and modification time.

    Raises:
        ConfigError: the file is missing, MuJoCo cannot load or compile it, or it is not a device (no, or
        unsupported, or unnamed joints).
    """
    path = device_path(model, key=key)
    return _read(str(path), os.stat(path).st_mtime, key)


def load_spec(model: str | Path, *, end_effector: str | None = "ee", tip: str | None = None,
              key: str = "model"):
    """Parse a device MJCF into an (uncompiled) ``mujoco.MjSpec`` without actuators and sensors, and check it.

    Args:
        model: a shipped name or an MJCF path (:func:`model_path`).
        end_effector: the site at the end effector (None: not checked).
        tip: the collision geom of a slave (``ee_tip``), None for a master.
        key: the config key named in error messages (``slave.model``).

    Returns:
        The spec (the caller adds actuators, sensors, the environment) and the checked :class:`Device`.

    Raises:
        ConfigError: one line naming ``key``, the file and what is wrong (:func:`check_model`).
    """
    info = device_info(model, key=key)
    spec, _ = _bare_spec(info.path, key)
    _check_role(info, end_effector=end_effector, tip=tip, key=key)
    return spec, Device(path=info.path, joints=info.joints, end_effector=end_effector, tip=tip,
                        moving_mass=info.moving_mass, home=info.home, removed=info.removed)


def _check_role(info: DeviceInfo, *, end_effector: str | None, tip: str | None, key: str) -> None:
    """The checks of :func:`check_model` that depend on the role (site, tip), on the cached facts; the tip's
    motion is checked on a compile (rare: only a slave in contact, once per file)."""
    if end_effector is not None and end_effector not in info.sites:
        raise ConfigError(f"{key}: {info.path.name} has no site {end_effector!r} (the end effector; sites: "
                          f"{', '.join(info.sites) or 'none'})")
    if tip is not None:
        _tip_moves(str(info.path), os.stat(info.path).st_mtime, tip, key)


@lru_cache(maxsize=64)
def _tip_moves(path: str, mtime: float, tip: str, key: str) -> None:
    spec, _ = _bare_spec(Path(path), key)
    check_model(spec.compile(), path=Path(path), end_effector=None, tip=tip, key=key)


def articulated(experiment) -> bool:
    """True when the experiment's devices come from MJCF (``master.model`` and ``slave.model``)."""
    return experiment.master.model is not None


def task_axes(experiment) -> int:
    """d, the number of task axes of the experiment (1 for the 1-DoF scene)."""
    dev = experiment.master
    if dev.model is None:
        return 1
    if dev.task == "joints":
        return len(device_info(dev.model, key="master.model").joints)
    return len(dev.task)


def axis_labels(experiment) -> tuple[str, ...]:
    """The names of the task axes (metrics' and recordings' suffixes): the master's ``task`` axes
    (``x``, ``y``, ``z``), or ``q0``, ``q1``, ... for ``task: joints``; ``()`` for the 1-DoF scene."""
    dev = experiment.master
    if dev.model is None:
        return ()
    if dev.task == "joints":
        return tuple(f"q{i}" for i in range(task_axes(experiment)))
    return tuple(dev.task)


def check_devices(experiment) -> None:
    """Every check of the devices that needs their MJCF: files, sites, joints, and equal task dimensions.

    Raises:
        ConfigError: naming the key (``master.model``, ``slave.end_effector``, ``slave.task`` ...).
    """
    dims = []
    for side in ("master", "slave"):
        dev = getattr(experiment, side)
        info = device_info(dev.model, key=f"{side}.model")
        if dev.task == "joints":
            dims.append(len(info.joints))
        else:
            if dev.end_effector not in info.sites:
                known = ", ".join(info.sites) or "none"
                raise ConfigError(f"{side}.end_effector: no site {dev.end_effector!r} in {dev.model} "
                                  f"(sites: {known})")
            dims.append(len(dev.task))
    from teleop_mj.config.schema import GEOMETRIC_ENVIRONMENTS

    env = experiment.environment
    if env.type in GEOMETRIC_ENVIRONMENTS:  # the slave touches it with its tip (core/contact.py)
        info = device_info(experiment.slave.model, key="slave.model")
        if TIP not in info.geoms:
            raise ConfigError(f"slave.model: environment.type {env.type} is touched by the slave's geom {TIP!r}, "
                              f"which {experiment.slave.model} does not have")
        _check_role(info, end_effector=None, tip=TIP, key="slave.model")
        if experiment.slave.task == "joints":  # f_e is a world-frame force: it has no joint-task components
            raise ConfigError(f"slave.task: environment.type {env.type} needs a position task ([x, y, z] or a "
                              f"subset): the contact force has no components along a joints task")
    if dims[0] != dims[1]:
        what = "joint counts" if experiment.master.task == "joints" else "task dimensions"
        raise ConfigError(f"slave.task: the {what} differ (master {dims[0]}, slave {dims[1]}): both devices "
                          f"need the same number of task axes")
    check_axes(experiment, dims[0])


def _profiles_fit(profile, d: int, key: str) -> None:
    if isinstance(profile, tuple):
        if len(profile) != d:
            raise ConfigError(f"{key}: {len(profile)} profiles for a task space of {d} axes")
    elif isinstance(profile.value, tuple):
        if len(profile.value) != d:
            raise ConfigError(f"{key}.value: {len(profile.value)} components for a task space of {d} axes")
    elif d != 1:
        raise ConfigError(f"{key}: one scalar profile for a task space of {d} axes; give a list of {d} profiles "
                          f"(one per axis) or a constant vector value")


def check_axes(experiment, d: int) -> None:
    """What a task space of d axes asks of the other sections, checked with the config: the operator's
    profiles (one per axis), the architecture's ``max_axes`` and its per-axis gains (lists of d), the
    sensors' estimators (per-axis estimation is ideal only for d > 1).

    Raises:
        ConfigError: naming the key.
    """
    from teleop_mj.config.registry import max_axes

    op = experiment.operator
    if op.type == "pid":
        _profiles_fit(op.reference, d, "operator.reference")
    elif op.type == "force":
        _profiles_fit(op.profile, d, "operator.profile")
    arch = experiment.architecture
    most = max_axes(arch.type)
    if most is not None and d > most:
        raise ConfigError(f"architecture.type: {arch.type} supports at most {most} task axis(es); the devices' "
                          f"task has {d}")
    for key, value in arch:
        if isinstance(value, tuple) and key != "type" and len(value) != d and all(
                isinstance(v, (int, float)) for v in value):
            raise ConfigError(f"architecture.{key}: {len(value)} values for a task space of {d} axes")
    for side in ("master", "slave"):
        kind = getattr(experiment.sensors, side).estimator.type
        if d > 1 and kind != "ideal":
            raise ConfigError(f"sensors.{side}.estimator.type: {kind} estimates one axis; a task space of {d} axes "
                              f"needs ideal (noise and quantisation apply per axis)")
