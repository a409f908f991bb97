"""How the core's kernels are compiled: :mod:`teleop_mj.jit` (the lowest layer, shared with ``estimation``)."""
from __future__ import annotations

from teleop_mj.jit import F8, I8, cache_dir, njit, source_key

__all__ = ["njit", "cache_dir", "F8", "I8", "source_key"]
