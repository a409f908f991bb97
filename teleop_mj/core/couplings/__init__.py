"""The couplings: one module per architecture family, each declaring :class:`~.spec.CouplingSpec` entries.

``register(spec)`` adds an architecture under ``spec.name`` (``architecture.type``); the engine runs any
registered spec. Adding an architecture is one module here (laws + spec) and one config.
"""
from __future__ import annotations

from teleop_mj.core.couplings.spec import CouplingSpec, Packet, Side, line_delay, min_delay, send_measurement

__all__ = ["CouplingSpec", "Packet", "Side", "send_measurement", "min_delay", "line_delay", "register",
           "registered", "spec_of"]

_REGISTRY: dict[str, CouplingSpec] = {}


def register(spec: CouplingSpec) -> CouplingSpec:
    """Add ``spec`` to the registry (once per name), and its config model to the config's registry (the
    config layer sits below and never imports this package: :mod:`teleop_mj.config.registry`)."""
    from teleop_mj.config.registry import register_model

    if spec.name in _REGISTRY:
        raise ValueError(f"architecture {spec.name!r} registered twice")
    _REGISTRY[spec.name] = spec
    register_model(spec.name, spec.config)
    return spec


def registered() -> dict[str, CouplingSpec]:
    """Every registered architecture, by name."""
    return dict(_REGISTRY)


def spec_of(name: str) -> CouplingSpec:
    """The spec of ``architecture.type`` ``name``; KeyError naming the registered ones if there is none."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown architecture {name!r} (one of: {', '.join(sorted(_REGISTRY))})") from None


# Registration by import, one line per family module (each calls register for its architectures).
from teleop_mj.core.couplings import four_channel  # noqa: E402,F401
from teleop_mj.core.couplings import two_layer  # noqa: E402,F401
