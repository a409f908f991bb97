"""The registry of couplings: ``architecture.type`` -> :class:`~teleop_mj.core.couplings.spec.CouplingSpec`.

A module of its own, below the family modules: a family imports ``register`` from here, and the package
(``teleop_mj.core.couplings``) imports the families, so no import goes in a circle.
"""
from __future__ import annotations

from teleop_mj.core.couplings.spec import CouplingSpec

__all__ = ["register", "registered", "spec_of"]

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
