"""Output directories that never hold half-written results.

``with staged(out_dir) as tmp:`` writes into a temporary sibling directory; only when the block completes
are the files moved into ``out_dir`` (created if needed, same file system, each move atomic). On any
exception the temporary directory is removed and ``out_dir`` is left as it was.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

__all__ = ["staged", "default_out"]


def default_out(name: str) -> Path:
    """``runs/<name>/`` in the current directory."""
    return Path("runs") / name


@contextlib.contextmanager
def staged(out_dir: str | Path, *, replaces: tuple[str, ...] = ()) -> Iterator[Path]:
    """Stage outputs for ``out_dir``. ``replaces``: the command's output names; those it did not write
    this time are removed from ``out_dir`` (a recording of an earlier run must not sit beside a new
    trace). Other files in ``out_dir`` are never touched."""
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        yield tmp
        out_dir.mkdir(parents=True, exist_ok=True)
        produced = {item.name for item in tmp.iterdir()}
        for name in replaces:
            stale = out_dir / name
            if name not in produced and stale.is_file():
                stale.unlink()
        for item in sorted(tmp.iterdir()):
            target = out_dir / item.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(item, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
