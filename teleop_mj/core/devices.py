"""Articulated devices: the shipped MJCF models, loading and checking any device MJCF, and their gravity
compensation.

Loading and checking a device file is one concept in one place, the config layer's
:mod:`teleop_mj.config.task` (the config checks need it before any work starts, and the config layer may
not import this one); this module re-exports it for the engine and adds what only the engine does with a
device: :func:`compensate_gravity`. The shipped models, their parameters and sources: docs/devices.md.

Gravity: the shipped models have MuJoCo's ``gravity="0 0 -9.81"`` and no compensation in the file (loaded
alone, an arm sags as a real one would). :func:`compensate_gravity` sets MuJoCo's body ``gravcomp`` to 1 on
every moving body, which adds ``qfrc_gravcomp = -(sum_b J_b^T m_b g)`` to the passive forces: the exact
gravity torque of the configuration, every step, at no Python cost.
"""
from __future__ import annotations

import mujoco

from teleop_mj.config.task import SHIPPED, TIP, Device, check_model, device_path, devices_dir, load_spec

__all__ = ["DEVICES_DIR", "SHIPPED", "TIP", "Device", "device_path", "load_spec", "check_model",
           "compensate_gravity"]

#: The shipped device models (``models/devices/``).
DEVICES_DIR = devices_dir()


def compensate_gravity(spec: mujoco.MjSpec) -> None:
    """Compensate gravity exactly: ``gravcomp = 1`` on every body of ``spec`` (the world has no mass).

    MuJoCo then applies ``-m_b g`` at each body's centre of mass as a passive force (``qfrc_gravcomp``,
    part of ``qfrc_passive``), so a device at rest stays at rest under gravity.
    """
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
