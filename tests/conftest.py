"""Shared fixtures: experiments built in code from the seed's base settings, seeded throughout."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from teleop_mj import config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def experiment(**sections) -> config.Experiment:
    """The seed's base experiment with nested overrides, e.g. experiment(channel={"delay": 3})."""
    data = config._resolve_extends(CONFIGS / "base" / "seed.yaml")
    data.setdefault("architecture", {"type": "four_channel"})
    data = config._merge(data, sections)
    return config.load_dict(data, name="test")


def rerun_cli() -> str | None:
    import sys

    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    exe = rerun_cli()
    if exe is None:
        pytest.fail("the rerun CLI (from rerun-sdk) is not installed")
    return subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
