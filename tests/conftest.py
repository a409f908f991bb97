"""Shared fixtures: experiments built in code from the seed's base settings, seeded throughout.

Tests marked ``slow`` (the gallery of every seed figure, the browser smoke test, the installed wheel, the
identification of every shipped config, the long-run memory checks) run only with ``--full``, which is
what CI runs (``.ci/run``); plain ``pytest`` leaves them out and says how many it left out.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from teleop_mj import config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--full", action="store_true", default=False,
                     help="also run the tests marked slow (what CI runs)")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Load (or, on a cold machine, compile and cache) the kernels before any test: every test then sees a
    warm cache, so no command prints the first-compile note in the middle of a test's output."""
    import teleop_mj.core.loop  # noqa: F401


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--full"):
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]


def experiment(**sections) -> config.Experiment:
    """The seed's base experiment with nested overrides, e.g. experiment(channel={"delay": 3})."""
    data = config.loading._resolve_extends(CONFIGS / "base" / "seed.yaml")
    data.setdefault("architecture", {"type": "four_channel"})
    data = config.loading._merge(data, sections)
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
