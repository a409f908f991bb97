"""Runtime limits and faults: memory estimates and limits, output paths, exit codes, signals, locks."""
from __future__ import annotations

import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from teleop_mj import channel, config, resources
from teleop_mj.cli import main
from teleop_mj.errors import ConfigError
from teleop_mj.sim import Simulation
from teleop_mj.sweep import parse_grid
from conftest import CONFIGS, ROOT

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
PP = CONFIGS / "pp_contact_sine.yaml"
ENV = {"PYTHONPATH": str(ROOT)}


def _cli(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "teleop_mj.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd or ROOT, env={**os.environ, **ENV})


def _one_line(proc: subprocess.CompletedProcess, code: int, needle: str) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------------------------------------------
# 13.1 Memory and work, estimated before allocating


def _peak(exp: config.Experiment) -> int:
    """tracemalloc peak [bytes] of building and running ``exp`` (imports warmed first)."""
    Simulation(config.load_dict({**exp.model_dump(mode="json"), "sim": {**exp.sim.model_dump(), "duration": 0.01}},
                                name="warm")).run()
    tracemalloc.start()
    try:
        Simulation(exp).run()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("path,overrides", [
    (FIG3, []),                                                              # ideal sensors, pid operator
    (CONFIGS / "fig14_scattering_pf_free_sine.yaml", []),                   # 6 wave signals, delay 10
    (CONFIGS / "fig27_two_layer_pf_contact_sine.yaml", []),                 # 8 tank signals
    (CONFIGS / "fig05_four_channel_noise.yaml", []),                        # noisy sensors, estimators
    (CONFIGS / "channel_pf.yaml", []),                                      # jitter + loss lines
    (PP, ["channel.delay=400000"]),                                         # delay lines dominate
    (PP, ["channel.jitter={type: uniform, max: 100000}"]),                  # jittery ring dominates
])
def test_estimate_bounds_the_measured_peak_within_a_factor_of_two(path, overrides):
    exp = config.load(path, ["sim.duration=4"] + overrides)
    est = resources.estimate(exp)
    peak = _peak(exp)
    variable = est.total_bytes - resources.FIXED_BYTES  # tracemalloc does not see the imports' memory
    assert peak <= variable <= 2 * peak, (variable, peak)


def test_signal_count_is_what_the_trace_holds():
    for path in (FIG3, CONFIGS / "fig27_two_layer_pf_contact_sine.yaml", CONFIGS / "channel_pf.yaml",
                 CONFIGS / "fig05_four_channel_noise.yaml"):
        exp = config.load(path, ["sim.duration=0.05"])
        est = resources.estimate(exp)
        result = Simulation(exp).run()
        assert est.signals == len(result.signals)
        assert est.trace_bytes == est.steps * est.signals * 8 == sum(v.nbytes for v in result.signals.values())


def test_delay_line_constants_match_the_allocations():
    """The per-slot constants against what the two line classes really allocate (two independent forms)."""
    n = 200_000
    tracemalloc.start()
    line = channel.DelayLine(n, idle=(0.0, 0.0))
    const = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    del line
    assert const == pytest.approx(resources.DELAY_LINE_BYTES_PER_SLOT * n, rel=0.01)
    import numpy as np

    delays, lost = np.full(10, n), np.zeros(10, dtype=bool)
    tracemalloc.start()
    net = channel.NetworkLine(delays, lost, idle=(0.0,), reorder=False, policy="hold")
    ring = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    del net
    assert ring == pytest.approx(resources.NETWORK_BYTES_PER_SLOT * (n + 1), rel=0.01)


@pytest.mark.parametrize("override,key", [
    ("channel.delay=1000000000", "channel.delay"),
    ("channel.delay_back=1000000000", "channel.delay_back"),
    ("channel.jitter={type: uniform, max: 1000000000}", "channel.jitter.max"),
    ("sim.duration=1e12", "sim.duration"),
    ("sim.dt=1e-12", "sim.duration"),
])
def test_blow_ups_are_refused_before_allocating(override, key):
    exp = config.load(FIG3, [override])
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=rf"^{key}: .*over the limit sim.max_memory_mb = 2048"):
            Simulation(exp)
        assert tracemalloc.get_traced_memory()[1] < 5 << 20  # refused before any buffer
    finally:
        tracemalloc.stop()


def test_limit_boundary_and_raising_it():
    exp = config.load(FIG3, ["channel.delay=100000000"])
    total = resources.estimate(exp).total_bytes
    at = config.load(FIG3, ["channel.delay=100000000", f"sim.max_memory_mb={total / resources.MB}"])
    assert resources.check(at).total_bytes == total  # exactly at the limit: accepted
    below = config.load(FIG3, ["channel.delay=100000000", f"sim.max_memory_mb={(total - 1024) / resources.MB}"])
    with pytest.raises(ConfigError, match="channel.delay"):
        resources.check(below)


def test_run_refuses_delay_back_with_one_line_and_writes_nothing(tmp_path: Path):
    out = tmp_path / "never"
    proc = _cli("run", str(FIG3), "--set", "channel.delay_back=1000000000", "--out", str(out))
    _one_line(proc, 2, "channel.delay_back: a delay line of 1000000000 samples")
    assert not any(tmp_path.iterdir())


def test_validate_prints_the_estimate(capsys):
    exp = config.load(FIG3, ["sim.duration=60"])
    est = resources.estimate(exp)
    assert main(["validate", str(FIG3), "--set", "sim.duration=60"]) == 0
    out = capsys.readouterr().out
    assert f"memory ~{est.total_bytes / resources.MB:.0f} MB (limit sim.max_memory_mb = 2048)" in out
    assert "60000 steps x 10 signals" in out
    assert main(["validate", str(FIG3), "--set", "sim.dt=1e-12"]) == 2
    assert "sim.duration: 20 s at sim.dt = 1e-12 s is 2e+13 steps" in capsys.readouterr().err
    # Raising the limit accepts it (validate only estimates: nothing is allocated).
    assert main(["validate", str(FIG3), "--set", "channel.delay=1000000000", "--set", "sim.max_memory_mb=1e6"]) == 0


def test_grid_size_limit_is_checked_before_expanding():
    data = config._resolve_extends(PP)
    assert len(parse_grid(["environment.stiffness=100:200:10"], data=data, max_points=10)[0].values) == 10
    with pytest.raises(ConfigError, match="11 points, over the limit --max-points = 10"):
        parse_grid(["environment.stiffness=100:200:11"], data=data, max_points=10)
    grid = ["environment.stiffness=100:200:10", "master.mass=0.1:1:10"]
    assert len(parse_grid(grid, data=data, max_points=100)) == 2
    with pytest.raises(ConfigError, match=r"^--grid: 100 points, over the limit --max-points = 99"):
        parse_grid(grid, data=data, max_points=99)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match="1e\\+09 points"):
            parse_grid(["channel.delay=1:400:1000000000"], data=data)
        assert tracemalloc.get_traced_memory()[1] < 5 << 20  # not the 7.45 GiB of linspace
    finally:
        tracemalloc.stop()


def test_sweep_refuses_a_huge_grid_with_one_line_and_writes_nothing(tmp_path: Path):
    out = tmp_path / "never"
    proc = _cli("sweep", str(PP), "--grid", "channel.delay=1:400:400", "--grid", "environment.stiffness=1:9:1000",
                "--out", str(out))
    _one_line(proc, 2, "--grid: 4e+05 points, over the limit --max-points = 100000")
    proc = _cli("sweep", str(PP), "--grid", "channel.delay=1,2", "--set", "sim.duration=1e12", "--out", str(out))
    _one_line(proc, 2, "sim.duration: 1e+12 s")
    assert not any(tmp_path.iterdir())
