"""teleop-mj: a MuJoCo-backed simulator for bilateral (force-feedback) teleoperation.

>>> import teleop_mj
>>> exp = teleop_mj.load("configs/fig03_four_channel_contact_sine.yaml", ["channel.delay=10"])
>>> result = teleop_mj.simulate(exp)
>>> result.metrics["contact_force_rmse"], result.signals["f_e"].shape

The names below are imported on first use (PEP 562): ``import teleop_mj`` alone, as every ``teleop-mj``
command does, costs no scipy, pydantic or MuJoCo import (``teleop-mj --help`` stays well under 0.5 s).
"""
from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from teleop_mj.errors import ConfigError, DivergenceError, InputError

__version__ = "0.1.0"

#: Modules that register the architectures and their config models when imported. The config layer
#: (:func:`teleop_mj.config.registry.config_model`) imports them on its first look-up, so loading a config
#: sees every architecture without the config naming a higher layer; a plain tuple, so ``import teleop_mj``
#: stays light.
ARCHITECTURE_PROVIDERS = ("teleop_mj.core.couplings",)

__all__ = [
    "Experiment",
    "Result",
    "Simulation",
    "simulate",
    "load",
    "load_dict",
    "ConfigError",
    "InputError",
    "DivergenceError",
    "__version__",
]

#: Public name -> the module that defines it.
_LAZY = {
    "Experiment": "teleop_mj.config",
    "load": "teleop_mj.config",
    "load_dict": "teleop_mj.config",
    "Result": "teleop_mj.core.loop",
    "Simulation": "teleop_mj.core.loop",
    "simulate": "teleop_mj.core.loop",
}

if TYPE_CHECKING:  # pragma: no cover
    from teleop_mj.config import Experiment, load, load_dict
    from teleop_mj.core.loop import Result, Simulation, simulate


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        # A submodule used as an attribute (``teleop_mj.config``), as when this package imported it eagerly.
        if not name.startswith("_") and importlib.util.find_spec(f"teleop_mj.{name}") is not None:
            return importlib.import_module(f"teleop_mj.{name}")
        raise AttributeError(f"module 'teleop_mj' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
