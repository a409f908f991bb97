"""The task space a config describes: which MJCF a device is, its joints and end-effector site, and the
number of task axes d, checked before any work starts.

A device with ``model`` is articulated (an MJCF file); without it, the 1-DoF slide of the shipped scene
(d = 1, today's scene bit for bit). The model path rule (:func:`model_path`): an absolute path; else
relative to the config file that names it (resolved when the file is loaded, as ``channel.jitter.file``);
else relative to the shipped ``models/`` folder (``devices/phantom3.xml``).

``task`` is a list of world position axes of the ``end_effector`` site (a subset of ``[x, y, z]``, in that
order of appearance) or ``joints`` (every hinge/slide joint of the model, in model order). Both devices
must have the same number of axes d. Only hinge and slide joints are supported (a ball or free joint is
refused). The MJCF is parsed (not compiled) once per file and modification time (:func:`device_info`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from teleop_mj.errors import ConfigError

__all__ = ["AXES", "DeviceInfo", "model_path", "device_info", "task_axes", "axis_labels", "articulated",
           "check_devices", "check_axes"]

#: The position axes a task may name, and their index in the world frame.
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class DeviceInfo:
    """What the engine needs to know of a device MJCF before compiling it.

    Attributes:
        path: the resolved file; joints: its hinge/slide joint names (model order); sites: its site names;
        gravity: the model's ``<option gravity>`` [m/s^2].
    """

    path: Path
    joints: tuple[str, ...]
    sites: tuple[str, ...]
    gravity: tuple[float, float, float]


def model_path(model: str) -> Path:
    """The MJCF file ``model`` names (see the module docstring for the rule)."""
    from teleop_mj.config.shipped import models_dir

    p = Path(model)
    return p if p.is_absolute() else models_dir() / p


@lru_cache(maxsize=64)
def _parse(path: str, mtime: float) -> DeviceInfo | str:
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(path)
    except Exception as exc:  # noqa: BLE001 - MuJoCo's parser raises ValueError or its own errors
        text = str(exc).strip().splitlines()
        return text[0] if text else type(exc).__name__
    joints, bad = [], []
    for j in spec.joints:
        if j.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            joints.append(j.name)
        else:
            bad.append(j.name or "(unnamed)")
    if bad:
        return f"only hinge and slide joints are supported (joint {bad[0]!r} is a ball or free joint)"
    if any(not name for name in joints):
        return "every joint must have a name"
    return DeviceInfo(Path(path), tuple(joints), tuple(s.name for s in spec.sites),
                      tuple(float(g) for g in spec.option.gravity))


def device_info(model: str, *, key: str) -> DeviceInfo:
    """The parsed device ``model`` (``key``: its config key, e.g. ``master.model``, for the messages).

    Raises:
        ConfigError: the file is missing, MuJoCo cannot parse it, or it has no (or unsupported) joints.
    """
    path = model_path(model)
    try:
        mtime = os.stat(path).st_mtime
    except OSError:
        raise ConfigError(f"{key}: {model}: no such MJCF file (absolute, relative to the config file, or "
                          f"to the shipped models folder)") from None
    info = _parse(str(path), mtime)
    if isinstance(info, str):
        raise ConfigError(f"{key}: {model}: {info}")
    if not info.joints:
        raise ConfigError(f"{key}: {model}: the model has no joints (a device needs at least one hinge or slide)")
    return info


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
