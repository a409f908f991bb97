"""The couplings: one module per architecture family, each declaring :class:`~.spec.CouplingSpec` entries.

``register(spec)`` adds an architecture under ``spec.name`` (``architecture.type``); the engine runs any
registered spec. Adding an architecture is one module here (laws + spec) and one config. A family module
takes ``register`` from :mod:`~teleop_mj.core.couplings.registry` (importing it from this package, which
imports the families, would be an import cycle).
"""
from __future__ import annotations

from teleop_mj.core.couplings.registry import register, registered, spec_of
from teleop_mj.core.couplings.spec import CouplingSpec, Packet, Side, line_delay, min_delay, send_measurement

__all__ = ["CouplingSpec", "Packet", "Side", "send_measurement", "min_delay", "line_delay", "register",
           "registered", "spec_of"]

# Registration by import, one line per family module (each calls register for its architectures).
from teleop_mj.core.couplings import four_channel  # noqa: E402,F401
from teleop_mj.core.couplings import wave  # noqa: E402,F401
from teleop_mj.core.couplings import tdpa  # noqa: E402,F401
from teleop_mj.core.couplings import model_mediated  # noqa: E402,F401
from teleop_mj.core.couplings import two_layer  # noqa: E402,F401
