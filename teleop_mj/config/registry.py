"""The architecture config models, by ``architecture.type``: filled from above, read by the loader.

An architecture (a coupling, :mod:`teleop_mj.core.couplings`) sits in a higher layer than the config, yet
``architecture`` is validated by the model its ``type`` names. So the config never imports an architecture:
the architectures put their models here when their package is imported (:func:`register_model`), and
:func:`config_model` imports the packages named in ``teleop_mj.ARCHITECTURE_PROVIDERS`` (a plain tuple of
module names in the top-level package) on the first look-up, so loading a config sees every architecture
whichever module is imported first.

Each model is registered with the smallest ``channel.delay`` its architecture runs with
(:func:`teleop_mj.core.couplings.spec.min_delay`, the one place that says it); the experiment's checks read
it here (:func:`min_delay`).
"""
from __future__ import annotations

import importlib

__all__ = ["register_model", "config_model", "models", "min_delay", "max_axes"]

_MODELS: dict[str, type] = {}
_MIN_DELAY: dict[str, int] = {}
_MAX_AXES: dict[str, int] = {}


def register_model(name: str, model: type, *, min_delay: int | None = None, max_axes: int | None = None) -> None:
    """Validate ``architecture`` sections whose ``type`` is ``name`` with the pydantic ``model``.

    Args:
        min_delay: the smallest ``channel.delay`` [samples] the architecture runs with, as
            :func:`teleop_mj.core.couplings.register` passes it from the coupling's spec.
        max_axes: the largest task-space dimension its laws support (``CouplingSpec.max_axes``; None: any).
    """
    known = _MODELS.get(name)
    if known is not None and known is not model:
        raise ValueError(f"architecture {name!r} registered twice")
    _MODELS[name] = model
    if min_delay is not None:
        _MIN_DELAY[name] = int(min_delay)
    if max_axes is not None:
        _MAX_AXES[name] = int(max_axes)


def _load_providers() -> None:
    import teleop_mj

    for module in teleop_mj.ARCHITECTURE_PROVIDERS:
        importlib.import_module(module)  # registers its models (a no-op once imported)


def models() -> dict[str, type]:
    """Every registered ``type`` -> config model."""
    _load_providers()
    return dict(_MODELS)


def config_model(name: str) -> type:
    """The config model of architecture ``name``; KeyError naming the registered ones if there is none."""
    _load_providers()
    try:
        return _MODELS[name]
    except KeyError:
        raise KeyError(f"unknown architecture {name!r} (one of: {', '.join(sorted(_MODELS))})") from None


def min_delay(name: str) -> int:
    """The smallest ``channel.delay`` [samples] architecture ``name`` runs with, as its coupling's spec
    declared it (:func:`teleop_mj.core.couplings.spec.min_delay`); 0 for a model registered without one.
    """
    _load_providers()
    return _MIN_DELAY.get(name, 0)


def max_axes(name: str) -> int | None:
    """The largest number of task axes architecture ``name`` supports (``CouplingSpec.max_axes``), None: any."""
    _load_providers()
    return _MAX_AXES.get(name)
