"""The kernels' compile cache: keyed by the package's sources, and the first compile announced."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from teleop_mj import jit

ROOT = Path(__file__).resolve().parents[1]


def test_the_cache_is_warm_only_once_it_holds_an_index(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    assert jit.cache_dir() == tmp_path / "cache"
    assert not jit.cache_is_warm()  # no folder
    (tmp_path / "cache" / "teleop_mj").mkdir(parents=True)
    assert not jit.cache_is_warm()  # an empty folder
    (tmp_path / "cache" / "teleop_mj" / "engine.run_block-1.py311.nbi").write_bytes(b"")
    assert jit.cache_is_warm()


def test_the_cache_key_follows_the_sources(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    key = jit.source_key()
    assert jit.cache_dir() == tmp_path / "teleop_mj" / f"numba-{key}" and len(key) == 16
    assert jit.source_key() == key  # deterministic


@pytest.mark.slow
def test_the_first_run_on_a_machine_says_it_compiles(tmp_path):
    """A cold cache: the CLI says it compiles (one line on stderr), then the same command is silent."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "teleop_mj.cli", "run", str(ROOT / "configs" / "fig03_four_channel_contact_sine.yaml"),
           "--set", "sim.duration=0.05", "--quiet"]
    first = subprocess.run([*cmd, "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "compiling the simulation kernels" in first.stderr
    again = subprocess.run([*cmd, "--out", str(tmp_path / "b")], capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0 and "compiling" not in again.stderr, again.stderr
