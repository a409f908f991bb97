"""Domain exceptions, each a subclass of the builtin it refines.

``ConfigError`` and ``InputError`` are user errors: the CLI prints their one-line message and exits 2.
``OutputError`` is an output that could not be written (disk full, directory in use by another run): one
line, exit 1. ``PlottingUnavailable``: a figure was asked for and matplotlib cannot be imported (checked
before any work): one line, exit 1. ``LiveError``: a live device could not be reached (nothing came
within ``operator.start_timeout``, ``operator.bind`` cannot be bound): one line, exit 1.
"""
from __future__ import annotations

__all__ = ["ConfigError", "InputError", "OutputError", "PlottingUnavailable", "DivergenceError", "LiveError"]


class ConfigError(ValueError):
    """An experiment config is invalid. The message names the offending key path and value."""


class InputError(ValueError):
    """An input file (log, CSV, trace) is unreadable, incomplete or non-finite."""


class OutputError(OSError):
    """An output could not be written (no space left, ``--out`` locked by another process); nothing was left."""


class PlottingUnavailable(ImportError):
    """Figures were asked for (``--plot``, ``plot``, ``gallery``) and matplotlib cannot be imported."""


class DivergenceError(RuntimeError):
    """A simulation left its bounds. The simulator records it as ``stable = False`` instead of raising."""


class LiveError(RuntimeError):
    """A live device (``operator.type: udp``) could not be reached: its address cannot be bound, or no packet
    came before ``operator.start_timeout``. The config is valid, so not exit 2: exit 1, one line."""
