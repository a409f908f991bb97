"""Sweeps: grid syntax and typing, identical tables on every backend, resume, failing points, maps."""
from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop_mj import config
from teleop_mj.cli import main
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import simulate
from teleop_mj.apps.sweep import TIMING_COLUMNS, parse_grid, run_sweep
from teleop_mj.apps.sweep.stability_map import map_data
from conftest import CONFIGS, ROOT

PP = CONFIGS / "pp_contact_sine.yaml"
#: Short runs in contact from the start (wall at 5 cm), with a force bound that a stiff pf wall exceeds.
SHORT = ["sim.duration=0.5", "environment.position=0.05", "sim.force_bound=150"]
#: 2 x 2 x 2 = 8 points; pf at 1e5 N/m leaves the force bound (diverged rows), so both outcomes appear.
GRID = ["architecture.type=pp,pf", "channel.delay=0,40", "environment.stiffness=200.0,100000.0"]


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text(), newline="")))


def _deterministic(path: Path) -> str:
    """The table without its timing columns, as text."""
    rows = list(csv.reader(io.StringIO(path.read_text(), newline="")))
    keep = [i for i, c in enumerate(rows[0]) if c not in TIMING_COLUMNS]
    return "\n".join(",".join(r[i] for i in keep) for r in rows)


def _base() -> dict:
    return config.loading._resolve_extends(PP)


# ------------------------------------------------------------------------------------------------------
# Grid parsing and typing


def test_integer_range_on_an_integer_key_gives_distinct_rounded_ints():
    (axis,) = parse_grid(["channel.delay=0:400:20"], data=_base())
    assert len(axis.values) == 20 and all(type(v) is int for v in axis.values)
    assert axis.values[:4] == (0, 21, 42, 63) and axis.values[-1] == 400
    assert len(set(axis.values)) == 20


def test_integer_range_on_a_float_key_gives_linspace_floats():
    (axis,) = parse_grid(["environment.stiffness=100:5000:20"], data=_base())
    assert all(type(v) is float for v in axis.values)
    assert axis.values[0] == 100.0 and axis.values[-1] == 5000.0
    assert axis.values[1] == pytest.approx(100 + 4900 / 19, rel=0, abs=1e-12)


def test_list_values_are_yaml_like_set():
    axes = parse_grid(["channel.delay=0,10", "architecture.type=pp,pf", "master.mass=0.5,1"], data=_base())
    assert [a.values for a in axes] == [(0, 10), ("pp", "pf"), (0.5, 1)]


@pytest.mark.parametrize(
    "items,needle",
    [
        (["channel.delay"], "expected KEY=V1,V2"),
        (["channel.delay="], "expected KEY=V1,V2"),
        (["=1,2"], "expected KEY=V1,V2"),
        (["channel.delay=1,,2"], "empty value"),
        (["channel.delay=0:400:x"], "N must be a finite number"),
        (["channel.delay=0:400:2.5"], "N must be an integer"),
        (["channel.delay=0:400:0"], "N must be an integer >= 1"),
        (["channel.delay=0.5:10:3"], "channel.delay takes integers"),
        (["channel.delay=0:5:20"], "only 6 distinct integers"),
        (["architecture.type=0:1:2"], "needs a numeric key"),
        (["master.mas=1,2"], "unknown key 'master.mas'"),
        (["architecture.nope=1,2"], "unknown key 'architecture.nope'"),
        (["channel.delay=1,1"], "given twice"),
        (["channel.delay=1", "channel.delay=2"], "given twice"),
        (["channel.delay=[1,2"], "cannot parse value"),
    ],
)
def test_grid_errors_name_the_item(items, needle):
    with pytest.raises(ConfigError, match="--grid") as info:
        parse_grid(items, data=_base())
    assert needle in str(info.value)


def test_grid_syntax_error_exits_2_with_one_line_and_writes_nothing(tmp_path: Path):
    out = tmp_path / "never"
    for args in (["--grid", "channel.delay=0:5:20"], ["--grid", "master.mas=1,2"],
                 ["--grid", "channel.delay=1,2", "--set", "channel.delay=3"],
                 ["--grid", "channel.delay=1,2", "--set", "slave.mass=-2"]):
        proc = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "sweep", str(PP), "--out", str(out), *args],
                              capture_output=True, text=True, timeout=60, cwd=ROOT,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2, proc.stderr
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert any(k in lines[0] for k in ("channel.delay", "master.mas", "slave.mass"))
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------------------------------------------------
# The table: content, canonical order, exact values


def test_serial_table_is_in_grid_order_with_exact_metrics_and_error_rows(tmp_path: Path):
    out = tmp_path / "s"
    grid = ["master.mass=-1,0.5", "channel.delay=0,40"]
    assert main(["sweep", str(PP), *sum((["--grid", g] for g in grid), []), *sum((["--set", o] for o in SHORT), []),
                 "--workers", "1", "--out", str(out), "--quiet"]) == 0
    rows = _rows(out / "results.csv")
    assert [(r["master.mass"], r["channel.delay"]) for r in rows] == [("-1", "0"), ("-1", "40"), ("0.5", "0"),
                                                                      ("0.5", "40")]
    for r in rows[:2]:  # the invalid value: recorded, not fatal
        assert r["error"] == "master.mass: Input should be greater than 0 (got -1)" and r["stable"] == ""
    for r in rows[2:]:
        assert r["error"] == "" and r["stable"] == "true" and r["steps"] == "500"
        # Values round-trip exactly: the same point simulated directly gives the very same floats.
        exp = config.load(PP, SHORT + [f"channel.delay={r['channel.delay']}", "master.mass=0.5"])
        m = simulate(exp).metrics
        assert float(r["position_rmse"]) == m["position_rmse"]
        assert float(r["max_penetration"]) == m["max_penetration"]
        assert int(r["contact_samples"]) == m["contact_samples"]


def test_same_table_serially_and_on_two_local_workers(tmp_path: Path):
    serial = run_sweep(PP, grid=GRID, overrides=SHORT, out=tmp_path / "serial", workers=1, progress=False)
    pool = run_sweep(PP, grid=GRID, overrides=SHORT, out=tmp_path / "pool", workers=2, progress=False)
    assert (serial.backend, pool.backend, pool.workers) == ("serial", "processes", 2)
    assert serial.ran == pool.ran == 8 and serial.errors == 0
    assert 0 < serial.unstable < 8  # both outcomes present: the comparison covers diverged rows too
    assert _deterministic(tmp_path / "serial" / "results.csv") == _deterministic(tmp_path / "pool" / "results.csv")


@pytest.mark.dask
def test_same_table_on_a_dask_local_cluster(tmp_path: Path):
    pytest.importorskip("distributed", reason="the optional dask extra (teleop-mj[dask]) is not installed")
    from distributed import LocalCluster

    run_sweep(PP, grid=GRID, overrides=SHORT, out=tmp_path / "serial", workers=1, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        s = run_sweep(PP, grid=GRID, overrides=SHORT, out=tmp_path / "dask", scheduler=cluster.scheduler_address,
                      progress=False)
    assert s.backend == "dask" and s.workers == 2 and s.ran == 8
    assert (s.engine, s.batches) == ("lockstep", 2)  # the default engine: one batch per architecture, as tasks
    assert _deterministic(tmp_path / "serial" / "results.csv") == _deterministic(tmp_path / "dask" / "results.csv")


# ------------------------------------------------------------------------------------------------------
# Resume


def test_resume_runs_only_the_missing_points_and_drops_a_truncated_row(tmp_path: Path):
    full = tmp_path / "full"
    run_sweep(PP, grid=GRID, overrides=SHORT, out=full, workers=1, progress=False)
    lines = (full / "results.csv").read_text().splitlines(keepends=True)
    part = tmp_path / "part"
    part.mkdir()
    # Header, rows 1, 2 and 5 complete, then row 6 cut in the middle (as a kill leaves it).
    (part / "results.csv").write_text("".join([lines[0], lines[1], lines[2], lines[5], lines[6][:25]]))
    ran = []
    s = run_sweep(PP, grid=GRID, overrides=SHORT, out=part, workers=1, progress=False,
                  on_outcome=lambda o: ran.append(tuple(v for _, v in o["point"])))
    assert (s.ran, s.skipped) == (5, 3)
    done = {tuple(r.split(",")[:3]) for r in (lines[1], lines[2], lines[5])}
    assert not done & {tuple(str(v) for v in p) for p in ran}
    assert _deterministic(part / "results.csv") == _deterministic(full / "results.csv")
    again = run_sweep(PP, grid=GRID, overrides=SHORT, out=part, workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, 8)


def test_killed_sweep_resumes_without_rerunning_finished_points(tmp_path: Path):
    out = tmp_path / "k"
    grid = ["channel.delay=0:22:12"]
    cmd = [sys.executable, "-m", "teleop_mj.cli", "sweep", str(PP), "--grid", grid[0], "--set", "sim.duration=10",
           "--workers", "1", "--engine", "process", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    csv_file = out / "results.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_file.exists() and csv_file.read_text().count("\n") >= 4:  # header + 3 rows
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    text = csv_file.read_text()
    complete = text.count("\n") - 1  # rows ended by a newline (a cut last row is not one)
    assert 3 <= complete < 12, "the sweep was not interrupted mid-way"
    ran = []
    s = run_sweep(PP, grid=grid, overrides=["sim.duration=10"], out=out, workers=1, progress=False,
                  on_outcome=lambda o: ran.append(o["point"][0][1]), engine="process")
    assert s.ran == len(ran) == 12 - complete and s.skipped == complete
    finished = {int(line.split(",")[0]) for line in text.splitlines()[1:complete + 1]}
    assert not finished & set(ran)
    assert [int(r["channel.delay"]) for r in _rows(csv_file)] == [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22]


def test_resume_with_another_base_config_is_refused(tmp_path: Path):
    out = tmp_path / "r"
    run_sweep(PP, grid=["channel.delay=0,1"], overrides=SHORT, out=out, workers=1, progress=False)
    with pytest.raises(ConfigError, match="another base config"):
        run_sweep(PP, grid=["channel.delay=0,1"], overrides=["sim.duration=0.6"], out=out, workers=1,
                  progress=False)
    with pytest.raises(ConfigError, match="holds a sweep over channel.delay"):
        run_sweep(PP, grid=["master.mass=1,2"], overrides=SHORT, out=out, workers=1, progress=False)


# ------------------------------------------------------------------------------------------------------
# Maps


def test_map_draws_one_panel_per_architecture(tmp_path: Path):
    out = tmp_path / "m"
    run_sweep(PP, grid=GRID, overrides=SHORT, out=out, workers=1, progress=False)
    panels = map_data(out, x="channel.delay", y="environment.stiffness")
    assert [p.title for p in panels] == ["pp", "pf"]
    pf = panels[1]
    assert pf.state.shape == (2, 2) and pf.state[1, 1] == "diverged"  # 1e5 N/m, 40 samples: force bound
    assert pf.state[0, 0] == "settled" and pf.metric[0, 0] > 0
    png = tmp_path / "map.png"
    assert main(["map", str(out), "--x", "channel.delay", "--y", "environment.stiffness", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_map_with_an_unfixed_parameter_exits_2(tmp_path: Path, capsys):
    out = tmp_path / "m"
    run_sweep(PP, grid=GRID, overrides=SHORT, out=out, workers=1, progress=False)
    assert main(["map", str(out), "--x", "channel.delay", "--y", "environment.stiffness", "--by", "none"]) == 2
    assert "architecture.type: varies" in capsys.readouterr().err
    assert main(["map", str(out), "--x", "channel.delay", "--y", "environment.stiffness", "--by", "none",
                 "--where", "architecture.type=pf", "--out", str(tmp_path / "pf.png")]) == 0


# ------------------------------------------------------------------------------------------------------
# Swapping the architecture of a four-channel config point by point (issue 12.2)


def test_grid_over_architecture_type_of_a_four_channel_config(tmp_path: Path):
    """``--grid architecture.type=pp,pf,four_channel`` on fig03 (transparent four-channel): every point runs
    (before: "architecture.transparent: unknown key" on every point), ``--set architecture.k_s`` reaches the
    swapped sections, and each row is exactly the single run of the same point."""
    fig03 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
    sets = ["sim.duration=2.0", "architecture.k_s=30.0"]  # contact from 1.47 s
    out = tmp_path / "s"
    assert main(["sweep", str(fig03), "--grid", "architecture.type=pp,pf,four_channel",
                 *sum((["--set", s] for s in sets), []), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    rows = _rows(out / "results.csv")
    assert [r["architecture.type"] for r in rows] == ["pp", "pf", "four_channel"]
    for r in rows:
        assert r["error"] == "" and r["stable"] == "true", r
        exp = config.load(fig03, sets + [f"architecture.type={r['architecture.type']}"])
        assert exp.architecture.k_s == 30.0
        m = simulate(exp).metrics
        assert int(r["contact_samples"]) == m["contact_samples"] > 0
        for key in ("contact_force_rmse", "position_rmse", "max_penetration"):
            assert float(r[key]) == m[key], (r["architecture.type"], key)
    # The four-channel point keeps fig03's transparent channels (its type did not change), the swapped
    # ones do not have them: PP and PF track the contact force worse than the transparent four-channel.
    by = {r["architecture.type"]: float(r["contact_force_rmse"]) for r in rows}
    assert by["four_channel"] < by["pf"] < by["pp"], by
    assert config.load(fig03, sets).architecture.transparent is True


def test_a_key_of_a_swept_section_type_is_typed_by_the_swept_types():
    """``operator.profile.value`` does not exist for the base's PID operator but does for ``force``, which
    the same grid sweeps: it is accepted (and typed float), and the PID points fail one by one; a key no
    swept type has is refused up front."""
    fig03 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
    base = config.loading._resolve_extends(fig03)
    axes = parse_grid(["operator.type=pid,force", "operator.profile.value=0:2:3"], data=base)
    assert axes[1].values == (0.0, 1.0, 2.0)  # floats: the schema's type, although START, STOP are ints
    with pytest.raises(ConfigError, match="unknown key 'operator.profil'"):
        parse_grid(["operator.type=pid,force", "operator.profil.value=0:2:3"], data=base)
    with pytest.raises(ConfigError, match="unknown key 'operator.profile'"):  # nothing swaps the PID away
        parse_grid(["operator.profile.value=0:2:3"], data=base)


def test_an_architecture_key_of_one_swept_type_is_accepted_and_fails_only_its_points(tmp_path: Path):
    """``architecture.gamma`` (four-channel only) with ``architecture.type=pp,four_channel``: typed by the
    type that has it (as ``operator.profile.value`` is), so the grid is accepted; the pp points fail one by
    one naming the key, the four-channel points run with the swept gamma; a key no swept type has is still
    refused up front."""
    fig03 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
    base = config.loading._resolve_extends(fig03)
    axes = parse_grid(["architecture.type=pp,four_channel", "architecture.gamma=0:1:3"], data=base)
    assert axes[1].values == (0.0, 0.5, 1.0)  # floats: four_channel's type
    with pytest.raises(ConfigError, match="unknown key 'architecture.gama'"):
        parse_grid(["architecture.type=pp,four_channel", "architecture.gama=0.5"], data=base)
    with pytest.raises(ConfigError, match="unknown key 'architecture.gamma'"):  # pp alone has no gamma
        parse_grid(["architecture.type=pp,pf", "architecture.gamma=0.5"], data=base)
    out = tmp_path / "s"
    assert main(["sweep", str(fig03), "--grid", "architecture.type=pp,four_channel", "--grid",
                 "architecture.gamma=0.5", "--set", "sim.duration=0.05", "--workers", "1", "--out", str(out),
                 "--quiet"]) == 0
    rows = {r["architecture.type"]: r for r in _rows(out / "results.csv")}
    assert "architecture.gamma" in rows["pp"]["error"] and rows["pp"]["stable"] == ""
    assert rows["four_channel"]["error"] == ""
    exp = config.load(fig03, ["sim.duration=0.05", "architecture.gamma=0.5"])
    assert float(rows["four_channel"]["position_rmse"]) == simulate(exp).metrics["position_rmse"]
