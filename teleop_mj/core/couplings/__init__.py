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
    """Add ``spec`` to the registry (once per name)."""
    if spec.name in _REGISTRY:
        raise ValueError(f"architecture {spec.name!r} registered twice")
    _REGISTRY[spec.name] = spec
    return spec


def registered() -> dict[str, CouplingSpec]:
    _load()
    return dict(_REGISTRY)


def spec_of(name: str) -> CouplingSpec:
    _load()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown architecture {name!r} (one of: {', '.join(sorted(_REGISTRY))})") from None


def _load() -> None:
    # The families register themselves on import.
    from teleop_mj.core.couplings import four_channel  # noqa: F401
