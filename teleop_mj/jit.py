"""How every kernel of the package is compiled: numba ``@njit`` with an on-disk cache, keyed deliberately.

Numba's own cache keys a function by its file's timestamp only: it does not notice an edit to a function in
another module that the kernel inlines, and a cached kernel keeps the module globals it saw as constants.
So the cache directory is keyed by a hash of the package's sources and numba's version: any edit to the
package compiles afresh (once), and two versions never share compiled code. ``NUMBA_CACHE_DIR`` set by the
user wins. Parameters always reach kernels as arguments (arrays), never as module globals.

First use on a machine compiles every kernel (about 8 s here, measured by ``teleop-mj bench``; the CLI
says so before it starts, :func:`cache_is_warm`); later processes load them from the cache in about 1 s.

A module of the lowest layer (it imports nothing of the package), so that every layer that defines kernels
(``estimation``, ``core``) compiles them the same way; :mod:`teleop_mj.jit` re-exports it.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import types

__all__ = ["njit", "cache_dir", "cache_is_warm", "F8", "I8", "source_key"]

_PACKAGE = Path(__file__).resolve().parent


def source_key() -> str:
    """Hash of every ``.py`` file of the package and of numba's version (16 hex digits)."""
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where compiled kernels are kept: ``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/teleop_mj/numba-KEY``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "teleop_mj" / f"numba-{source_key()}"


def cache_is_warm() -> bool:
    """True when :func:`cache_dir` already holds compiled kernels (an index file of numba's cache)."""
    d = cache_dir()
    return d.is_dir() and next(d.rglob("*.nbi"), None) is not None


# Before any kernel is decorated: the cache locator reads it at decoration time.
numba.config.CACHE_DIR = str(cache_dir())

#: Array types of the kernels' fixed signatures (C-contiguous float64 / int64 vectors).
F8 = types.float64[::1]
I8 = types.int64[::1]


def njit(*args, **kwargs):
    """``numba.njit`` with the cache on (the package's only way to compile a kernel)."""
    kwargs.setdefault("cache", True)
    return numba.njit(*args, **kwargs)
