"""``teleop-mj bench``: its output contract (``--quick``), its bad input, and the figures it reports.

The contract (docs/contract.md): per architecture, µs per step of the loop and of the full run next to a
bare ``mj_step`` loop, and their ratios. The checks here read the printed numbers back and hold them to
their own definitions (each ratio is its two columns divided; the breakdown adds up to the full run), so
a table that printed anything else would fail; the timings themselves are the machine's.
"""
from __future__ import annotations

import re

import pytest

from teleop_mj.apps import bench
from teleop_mj.cli import main

NUM = r"(\d+\.\d+)"


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> str:
    """One ``bench --quick`` over pp and four_channel."""
    import contextlib
    import io

    args = ["bench", "--quick", "--only", "pp", "--only", "four_channel"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(args) == 0
    return out.getvalue()


def test_rows_give_bare_loop_full_and_their_ratios(quick):
    for name in ("pp", "four_channel"):
        m = re.search(rf"^{name}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}$", quick, re.M)
        assert m, quick
        bare, loop, loop_ratio, full, full_ratio = map(float, m.groups())
        assert 0 < bare and 0 < loop < full  # the full run contains the loop
        # printed to 2 decimals: the ratio of the printed columns agrees to their rounding
        assert loop_ratio == pytest.approx(loop / bare, abs=0.01 + 0.01 * loop / bare)
        assert full_ratio == pytest.approx(full / bare, abs=0.01 + 0.01 * full / bare)
    assert "targets (issue 14): loop/bare <= 1.3, full/bare <= 1.8" in quick


def test_the_breakdown_adds_up_to_the_full_run(quick):
    for name in ("pp", "four_channel"):
        full = float(re.search(rf"^{name}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}", quick, re.M).group(4))
        loop = float(re.search(rf"^{name}\s+{NUM}\s+{NUM}", quick, re.M).group(2))
        parts = re.search(rf"^{name}" + rf"\s+(-?\d+\.\d+)" * 6 + "$", quick, re.M)
        assert parts, quick
        build, loop_part, collect, files, rrd, other = map(float, parts.groups())
        # the row's loop is the engine alone (a run without outputs), this one the best full run's loop with
        # its recording streamed: both are the loop of a whole run, neither is the full run
        assert 0 < loop < full and 0 < loop_part < full
        assert sum((build, loop_part, collect, files, rrd, other)) == pytest.approx(full, abs=0.07)
        assert min(build, collect, files, rrd) >= 0 and rrd > 0  # the recording was written


def test_every_architecture_a_config_can_name_is_benchmarked():
    """Without --only, bench runs every registered coupling, which are all the types a config accepts."""
    from teleop_mj.config.registry import models
    from teleop_mj.cli.commands.bench import _check

    assert bench.architectures() == sorted(models())
    parsed = type("Args", (), dict(duration=1.0, repeat=1, worlds=1, worlds_duration=0.1, only=None))()
    assert _check(parsed) == bench.architectures()


def test_the_worlds_kernel_and_the_compile_line(quick):
    m = re.search(rf"kernel over 20 worlds of pp \(0\.2 s each, .*; models of at most 20 worlds, core\.worlds\.TILE\): "
                  rf"{NUM} µs per world-step \(target <= 0\.6\); bare mj_step of a 20-world model in free motion: "
                  rf"{NUM} µs per world-step; build {NUM} s; 20 of 20 worlds ran to the end", quick)
    assert m, quick
    assert float(m.group(1)) > 0 and float(m.group(2)) > 0
    assert "first run: compile probe skipped (--quick)" in quick
    assert re.search(rf"^bare mj_step loop, contact detection on: {NUM} µs/step, off", quick, re.M)
    assert re.search(rf"^1 s experiment at 1 kHz \(fig03_four_channel_contact_sine\.yaml\), .*: {NUM} s wall", quick,
                     re.M)


@pytest.mark.parametrize("args, needle", [
    (["--repeat", "0"], "--repeat: must be >= 1 (got 0)"),
    (["--duration", "-1"], "--duration: must be > 0 (got -1.0)"),
    (["--worlds", "0"], "--worlds: must be >= 1 (got 0)"),
    (["--only", "no_such_thing"], "--only: unknown architecture 'no_such_thing'"),
])
def test_bad_input_exits_2_with_one_line(capsys, args, needle):
    assert main(["bench", "--quick", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_worlds_figures_count_every_world_step():
    w = bench.worlds_figures("pp", n=3, duration=0.05, repeat=1)
    assert w["worlds"] == 3 and w["steps"] == 50 and w["completed"] == 3
    assert w["us_per_world_step"] > 0 and w["bare_us_per_world_step"] > 0
    assert w["tile"] == 3 and w["one_model_us"] is None  # 3 worlds: one model already


@pytest.mark.slow
def test_compile_probe_cold_compiles_and_warm_loads():
    c = bench.compile_figures()
    for key in ("cold", "warm"):
        assert set(c[key]) == {"import_s", "first_run_s", "process_s"}
        assert c[key]["process_s"] > c[key]["import_s"] > 0
    # kernels compile on first use (the first run), not at import: compiling costs more than loading the cache
    assert c["cold"]["first_run_s"] > c["warm"]["first_run_s"] + 1.0
    assert c["cold"]["process_s"] > c["warm"]["process_s"] + 1.0


def test_the_multi_dof_entry_reports_its_loop_against_a_bare_loop(quick):
    """Issue 16: the 3-DoF master + 7-DoF slave loop next to a bare Python loop on the same model."""
    m = re.search(rf"^multi-DoF \((\S+), 3 joints, driving (\S+), 7 joints; pp, 3-D position task\): bare {NUM} "
                  rf"µs/step, loop {NUM} µs/step, loop/bare {NUM} \(target issue 16: <= 2\)$", quick, re.M)
    assert m, quick
    bare, loop, ratio = map(float, m.groups()[2:])
    assert 0 < bare and 0 < loop
    assert ratio == pytest.approx(loop / bare, abs=0.01 + 0.01 * loop / bare)
