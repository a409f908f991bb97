"""Experiment configuration, the lowest layer above :mod:`teleop_mj.errors`.

* :mod:`~teleop_mj.config.schema`: the strict, frozen models of every section (units in their docstrings).
* :mod:`~teleop_mj.config.loading`: safe YAML, ``extends:``, ``--set`` overrides, validation into an
  :class:`Experiment`, one-line :class:`~teleop_mj.errors.ConfigError` messages naming the key.
* :mod:`~teleop_mj.config.registry`: the architecture config models, registered from above.
* :mod:`~teleop_mj.config.shipped`: the configs and models shipped inside the package.

The public names of the first two are re-exported here (``from teleop_mj.config import load, Experiment``).
"""
from __future__ import annotations

from teleop_mj.config import loading, registry, schema  # noqa: F401  (submodules as attributes)
from teleop_mj.config.loading import *  # noqa: F401,F403
from teleop_mj.config.loading import __all__ as _loading_all
from teleop_mj.config.schema import *  # noqa: F401,F403
from teleop_mj.config.schema import __all__ as _schema_all

__all__ = [*_schema_all, *_loading_all]
