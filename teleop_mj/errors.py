"""Domain exceptions, each a subclass of the builtin it refines.

``ConfigError`` and ``InputError`` are user errors: the CLI prints their one-line message and exits 2.
"""
from __future__ import annotations

__all__ = ["ConfigError", "InputError", "DivergenceError"]


class ConfigError(ValueError):
    """An experiment config is invalid. The message names the offending key path and value."""


class InputError(ValueError):
    """An input file (log, CSV, trace) is unreadable, incomplete or non-finite."""


class DivergenceError(RuntimeError):
    """A simulation left its bounds. The simulator records it as ``stable = False`` instead of raising."""
