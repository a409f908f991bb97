"""The architecture config models, by ``architecture.type``: filled from above, read by the loader.

An architecture (a coupling, :mod:`teleop_mj.architectures`) sits in a higher layer than the config, yet
``architecture`` is validated by the model its ``type`` names. So the config never imports an architecture:
the architectures put their models here when their package is imported (:func:`register_model`), and
:func:`config_model` imports the packages named in ``teleop_mj.ARCHITECTURE_PROVIDERS`` (a plain tuple of
module names in the top-level package) on the first look-up, so loading a config sees every architecture
whichever module is imported first.
"""
from __future__ import annotations

import importlib

__all__ = ["register_model", "config_model", "models"]

_MODELS: dict[str, type] = {}


def register_model(name: str, model: type) -> None:
    """Validate ``architecture`` sections whose ``type`` is ``name`` with the pydantic ``model``."""
    known = _MODELS.get(name)
    if known is not None and known is not model:
        raise ValueError(f"architecture {name!r} registered twice")
    _MODELS[name] = model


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
