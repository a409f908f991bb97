"""How every kernel of the package is compiled: numba ``@njit`` with an on-disk cache, keyed deliberately.

Numba's own cache keys a function by its file's timestamp only: it does not notice an edit to a function in
another module that the kernel inlines, and a cached kernel keeps the module globals it saw as constants.
So the cache directory is keyed by a hash of the package's sources and numba's version: any edit to the
package compiles afresh (once), and two versions never share compiled code. ``NUMBA_CACHE_DIR`` set by the
user wins. Parameters always reach kernels as arguments (arrays), never as module globals.

A kernel with a signature (``@njit(SIG)``) is compiled when it is first needed, not when its module is
imported: a run compiles (or loads from the cache) the engine and the laws it uses (:func:`ready`), so a
command that only reads configs compiles nothing and the first run on a machine compiles only what it
runs (the engine and one family's laws: about 6 s here; the CLI says so before it starts,
:func:`cache_is_warm`); later processes load them from the cache.

A module of the lowest layer (it imports nothing of the package), so that every layer that defines kernels
(``estimation``, ``core``) compiles them the same way; :mod:`teleop_mj.jit` re-exports it.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import types

__all__ = ["njit", "ready", "cache_dir", "cache_is_warm", "F8", "I8", "source_key"]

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
    """``numba.njit`` with the cache on (the package's only way to compile a kernel).

    ``njit(SIG)``: the kernel is compiled for ``SIG`` on first use (:func:`ready`, or a call), not at import;
    ``SIG`` is kept as ``kernel.signature`` (what the engine's first-class function arguments require).
    """
    kwargs.setdefault("cache", True)
    if args and isinstance(args[0], numba.core.typing.templates.Signature):
        sig, rest = args[0], args[1:]
        # A kernel of fixed signature (the engine, the laws) only touches the arrays it is given: without
        # numba's reference counting (NRT) it neither increfs nor decrefs its array arguments, which cost
        # ~10 ns per array per call (measured: 0.26 of 0.58 us per world-step of the engine's pp loop went
        # to the channel's two calls alone). One that allocates says ``_nrt=True``.
        kwargs.setdefault("_nrt", False)

        def decorate(fn):
            kernel = numba.njit(*rest, **kwargs)(fn)
            kernel.signature = sig
            return kernel

        return decorate
    return numba.njit(*args, **kwargs)


def ready(*kernels) -> None:
    """Compile each kernel for its ``signature`` (or load it from the cache), once; others are left as they are."""
    for kernel in kernels:
        sig = getattr(kernel, "signature", None)
        if sig is None:
            continue
        if tuple(sig.args) not in kernel.overloads:
            kernel.compile(sig)
        # As an eagerly compiled kernel: the engine then calls its machine code directly (a dispatcher that
        # may still compile is called through a slow generic path, ~100 us per sample).
        kernel.disable_compile()
