"""Teleoperation couplings: one interface (:class:`Coupling`), one registry.

Importing this package registers every shipped architecture (``architecture.type``).
"""
from __future__ import annotations

from teleop_mj.architectures.base import Coupling, Entry, config_model, create, register, registered

# Registration by import; keep one line per architecture module.
from teleop_mj.architectures import four_channel  # noqa: E402,F401
from teleop_mj.architectures import wave  # noqa: E402,F401
from teleop_mj.architectures import tdpa  # noqa: E402,F401
from teleop_mj.config.registry import register_model  # noqa: E402

# The config sits below this package and never imports it: it validates ``architecture`` with the models
# registered here (teleop_mj.config.registry).
for _entry in registered().values():
    register_model(_entry.name, _entry.config)
del _entry

__all__ = ["Coupling", "Entry", "config_model", "create", "register", "registered"]
