"""Write a command's outputs all at once: into a temporary sibling directory, then move into place.

If anything fails while writing, the temporary directory is removed and ``DIR`` is left as it was, so no
half-written output remains (docs/CONTRACT exit-code rules).
"""
from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["staged_output", "default_out_dir"]


def default_out_dir(input_path: str | Path) -> Path:
    """``runs/<input stem>/`` relative to the current directory."""
    return Path("runs") / Path(input_path).stem


@contextlib.contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary directory; on normal exit move its files into ``out_dir`` (created if needed).

    Files already in ``out_dir`` with the same names are replaced; other files there are kept.
    """
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir()):
            item.replace(out / item.name)  # same filesystem: an atomic rename per file
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
