"""The registry of couplings, by ``architecture.type`` (a leaf module: the family modules import
:func:`register` from here, so the package that imports the families is never imported back by them)."""
from __future__ import annotations

from teleop_mj.core.couplings.spec import CouplingSpec, min_delay

__all__ = ["register", "registered", "spec_of"]

_REGISTRY: dict[str, CouplingSpec] = {}


def register(spec: CouplingSpec) -> CouplingSpec:
    """Add ``spec`` to the registry (once per name), and its config model with its :func:`min_delay` to the
    config's registry (the config layer sits below and never imports this package:
    :mod:`teleop_mj.config.registry`; it refuses a smaller ``channel.delay`` with a ConfigError)."""
    from teleop_mj.config.registry import register_model

    if spec.name in _REGISTRY:
        raise ValueError(f"architecture {spec.name!r} registered twice")
    _REGISTRY[spec.name] = spec
    register_model(spec.name, spec.config, min_delay=min_delay(spec), max_axes=spec.max_axes)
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
