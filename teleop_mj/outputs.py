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
def staged(out_dir: str | Path) -> Iterator[Path]:
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        yield tmp
        out_dir.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir()):
            target = out_dir / item.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(item, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
