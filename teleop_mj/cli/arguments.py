"""Argument types shared by the commands (argparse lives in the CLI layer only)."""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["out_dir_arg"]


def out_dir_arg(text: str) -> Path:
    """argparse ``type`` of ``--out``: an empty value (``--out "$UNSET"``) is an error, not the current folder."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path (an unset shell variable?); give a directory, e.g. --out .")
    return Path(text)
