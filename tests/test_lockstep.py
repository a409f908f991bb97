"""Lockstep sweeps (teleop_mj.apps.sweep.lockstep): batches of points as worlds of one model, same rows as
the process engine.

The reference for every row is the process engine's row of the same point (one point, one model:
:func:`teleop_mj.apps.sweep.point.evaluate`), computed independently here. Rows of worlds MuJoCo does not
constrain (a spring environment) and rows of worlds at their walls must be equal text: the scene starts
MuJoCo's constraint solver cold, so no world's solve depends on the others (docs/sweeps.md "Lockstep
engine"); the stability class, the stop reason and the steps are always equal.
"""
from __future__ import annotations

import csv
import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop_mj import config
from teleop_mj.apps.sweep import TIMING_COLUMNS, lockstep, run_sweep
from teleop_mj.apps.sweep.grid import parse_grid, points
from teleop_mj.apps.sweep.point import evaluate
from teleop_mj.cli import main
from conftest import CONFIGS, ROOT

PP = CONFIGS / "pp_contact_sine.yaml"
#: In contact from the start (wall at 5 cm), a force bound a stiff delayed pf exceeds, noisy master sensor.
SHORT = ["sim.duration=0.5", "environment.position=0.05", "sim.force_bound=150",
         "sensors.master.position_noise=1e-5"]
#: 2 x 2 x 3 x 2 x 2 x 2 = 96 points: architectures, walls and springs, delays, stiffnesses, a lossy or
#: lossless line, two seeds (noise and loss draws).
MIXED = ["architecture.type=pp,pf", "environment.type=wall,spring", "channel.delay=0,7,40",
         "environment.stiffness=200.0,3000.0", "channel.loss=0.0,0.2", "sim.seed=1,2"]


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text(), newline="")))


def assert_rows_agree(got: list[dict[str, str]], ref: list[dict[str, str]]) -> None:
    """Rows in the same order and columns, equal text in every column but the timings."""
    assert [list(r)[:6] for r in got] == [list(r)[:6] for r in ref]
    assert list(got[0]) == list(ref[0])
    for g, r in zip(got, ref):
        cols = [c for c in r if c not in TIMING_COLUMNS]
        assert {c: g[c] for c in cols} == {c: r[c] for c in cols}


def test_lockstep_rows_equal_process_rows_on_a_mixed_grid(tmp_path: Path):
    kw = dict(grid=MIXED, overrides=SHORT, workers=1, progress=False)
    ls = run_sweep(PP, out=tmp_path / "lockstep", engine="lockstep", worlds=32, **kw)
    pr = run_sweep(PP, out=tmp_path / "process", engine="process", **kw)
    assert (ls.engine, pr.engine) == ("lockstep", "process")
    # one structure (architecture.type is structural): 48 points per architecture, in batches of <= 32
    assert ls.batches == 4 and ls.ran == pr.ran == 96 and ls.errors == pr.errors == 0
    got, ref = _rows(tmp_path / "lockstep" / "results.csv"), _rows(tmp_path / "process" / "results.csv")
    assert_rows_agree(got, ref)
    # the grid covers what it claims: every stability class, contact, lost packets, different seeds
    assert {r["stability"] for r in ref} >= {"settled", "diverged"}
    assert any(int(r["contact_samples"]) > 0 for r in ref if r["environment.type"] == "wall")
    seeds = {r["sim.seed"]: r["position_rmse"] for r in ref if r["channel.loss"] == "0.2"
             and r["channel.delay"] == "7" and r["architecture.type"] == "pp" and r["environment.type"] == "spring"
             and r["environment.stiffness"] == "200.0"}
    assert len(set(seeds.values())) == 2  # the seeds change the draws (the loss and the noise)


def _points(grid: list[str], overrides: list[str]):
    base = config.apply_overrides(config.loading._resolve_extends(PP), config.parse_overrides(overrides))
    return base, list(points(parse_grid(grid, data=base)))


def test_one_diverging_world_does_not_disturb_the_others():
    # four_channel on a stiff spring with 12 samples of delay diverges within 0.3 s (tests/test_worlds.py);
    # beside it: springs and walls, each bit for bit
    base, pts = _points(["environment.type=spring,wall", "environment.stiffness=200.0,3800.0",
                         "channel.delay=0,12"],
                        ["architecture.type=four_channel", "sim.duration=1.5", "environment.position=0.05"])
    got = lockstep.evaluate_batch(base, pts, name="t")
    ref = [evaluate(base, p, name="t") for p in pts]
    diverged = [g for g in got if g["metrics"]["stability"] == "diverged"]
    assert len(diverged) >= 1 and len(diverged) < len(pts)
    for g, r in zip(got, ref):
        assert g["point"] == r["point"] and g["error"] == r["error"] == ""
        assert (g["stable"], g["reason"]) == (r["stable"], r["reason"])
        gm = {k: v for k, v in g["metrics"].items() if k != "us_per_step"}
        rm = {k: v for k, v in r["metrics"].items() if k != "us_per_step"}
        assert set(gm) == set(rm)
        assert gm == rm or all(gm[k] == v or (v != v and gm[k] != gm[k]) for k, v in rm.items())
    # the diverged world stopped where its single run stopped, before the end
    for g, r in zip(got, ref):
        if g["metrics"]["stability"] == "diverged":
            assert g["metrics"]["steps"] == r["metrics"]["steps"] < 1500


def test_batches_follow_the_structure_and_the_memory_bound(monkeypatch):
    base, pts = _points(["sim.duration=0.5,0.6", "architecture.type=pp,pf", "channel.delay=0:30:7"], [])
    got = lockstep.batches(base, pts, name="t", worlds=3)
    assert sorted(p for b in got for p in b) == sorted(pts)  # every point once
    for b in got:
        assert 1 <= len(b) <= 3
        assert len({lockstep.structure_key(p) for p in b}) == 1  # one duration and architecture per batch
    assert [len(b) for b in got] == [3, 3, 1] * 4
    # a batch's memory estimate stays under BATCH_BYTES: a bound below two worlds leaves batches of one
    one = lockstep.batch_size(base, pts[0], name="t")
    from teleop_mj.core import resources

    per_world = resources.estimate(config.load_dict(config.apply_overrides(base, list(pts[0])), name="t")).run_bytes
    monkeypatch.setattr(lockstep, "BATCH_BYTES", int(1.5 * per_world))
    assert one == lockstep.BATCH_WORLDS and lockstep.batch_size(base, pts[0], name="t") == 1
    # keys that do not change the structure share a batch; a section holding a structural key does not
    assert lockstep.structure_key((("channel.delay", 3), ("master.mass", 1.0))) == ()
    assert lockstep.structure_key((("sim", {"duration": 1.0}),)) == (("sim", "{'duration': 1.0}"),)


def test_invalid_points_and_lone_structures_run_as_the_process_engine(tmp_path: Path):
    grid = ["master.mass=-1,0.5,0.7", "channel.delay=0,9"]
    ls = run_sweep(PP, grid=grid, overrides=SHORT, out=tmp_path / "l", workers=1, progress=False)
    pr = run_sweep(PP, grid=grid, overrides=SHORT, out=tmp_path / "p", workers=1, progress=False, engine="process")
    assert ls.errors == pr.errors == 2
    assert_rows_agree(_rows(tmp_path / "l" / "results.csv"), _rows(tmp_path / "p" / "results.csv"))


def test_rrd_writes_each_worlds_recording(tmp_path: Path):
    s = run_sweep(PP, grid=["channel.delay=0,5"], overrides=["sim.duration=0.2"], out=tmp_path / "r", rrd=True,
                  workers=1, progress=False)
    assert s.batches == 1 and s.errors == 0
    names = sorted(p.name for p in (tmp_path / "r" / "points").iterdir())
    assert names == ["channel.delay=0.rrd", "channel.delay=5.rrd"]
    assert all((tmp_path / "r" / "points" / n).stat().st_size > 1000 for n in names)


def test_a_killed_lockstep_sweep_resumes_to_the_same_table(tmp_path: Path):
    grid = ["channel.delay=0:22:12"]
    # at the wall; 20 s points so that a batch takes ~50 ms and the kill lands mid-way
    sets = ["sim.duration=20", "environment.position=0.05"]
    ref = tmp_path / "ref"
    run_sweep(PP, grid=grid, overrides=sets, out=ref, workers=1, progress=False, worlds=2)
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "teleop_mj.cli", "sweep", str(PP), "--grid", grid[0], "--set", sets[0], "--set",
           sets[1], "--workers", "1", "--worlds", "2", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    csv_file = out / "results.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_file.exists() and csv_file.read_text().count("\n") >= 4:  # header + 3 rows: a batch cut
            break
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    text = csv_file.read_text()
    complete = text.count("\n") - 1
    assert 3 <= complete < 12, "the sweep was not interrupted mid-way"
    finished = {int(line.split(",")[0]) for line in text.splitlines()[1:complete + 1]}
    ran = []
    s = run_sweep(PP, grid=grid, overrides=sets, out=out, workers=1, progress=False, worlds=2,
                  on_outcome=lambda o: ran.append(o["point"][0][1]))
    assert s.ran == len(ran) == 12 - complete and s.skipped == complete
    assert not finished & set(ran)
    # whole batches were run again (their finished rows not rewritten): the table is the uninterrupted one
    assert s.batches == 6 - complete // 2

    def table(path: Path) -> list[list[str]]:
        rows = list(csv.reader(io.StringIO(path.read_text(), newline="")))
        keep = [i for i, c in enumerate(rows[0]) if c not in TIMING_COLUMNS]
        return [[r[i] for i in keep] for r in rows]

    assert table(csv_file) == table(ref / "results.csv")


def test_engine_option(tmp_path: Path, capsys):
    with pytest.raises(SystemExit) as err:
        main(["sweep", str(PP), "--grid", "channel.delay=0,1", "--engine", "threads", "--out", str(tmp_path / "x")])
    assert err.value.code == 2 and "--engine" in capsys.readouterr().err
    assert main(["sweep", str(PP), "--grid", "channel.delay=0,1", "--set", "sim.duration=0.1", "--worlds", "0",
                 "--out", str(tmp_path / "y")]) == 2
    assert capsys.readouterr().err.strip().endswith("--worlds: must be >= 1 (got 0)")
    assert not (tmp_path / "y").exists()


def test_bench_sweep_reports_both_engines(capsys):
    assert main(["bench-sweep", "--duration", "0.3", "--points", "4", "--workers", "1", "--worlds", "2",
                 "--kernel-worlds", "3", "--no-map"]) == 0
    out = capsys.readouterr().out
    num = r"\s+(\d+\.\d+)"
    for engine in ("process", "lockstep"):
        m = re.search(rf"^{engine}, 1 worker \(in-process\)" + num * 7 + "$", out, re.M)
        assert m, out
        warm, cold, start, point_s, occupancy, us_loop, us_all = map(float, m.groups())
        # all-in µs per world-step is the warm wall time over the world-steps: the two columns are one figure
        assert warm * us_all * 300 / 1e6 == pytest.approx(1.0, rel=0.02)
        assert 0 < us_loop <= us_all  # the loop is part of the point's time
    assert re.search(r"^lockstep kernel, 3 worlds of pp in one model \(delays 0..400, walls 100..5000 N/m\): "
                     r"\d+\.\d+ us per world-step \(loop only, best of 3", out, re.M)
    assert re.search(r"^lockstep vs process, warm pts/s: \d+\.\d+x on 1 worker", out, re.M)
