"""Runtime limits and faults: memory estimates and limits, output paths, exit codes, signals, locks."""
from __future__ import annotations

import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from teleop_mj import config
from teleop_mj.core import channel
from teleop_mj.core import resources
from teleop_mj.cli import main
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import Simulation
from teleop_mj.apps.sweep import parse_grid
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


@pytest.mark.parametrize("path", [FIG3, CONFIGS / "fig27_two_layer_pf_contact_sine.yaml", CONFIGS / "channel_pf.yaml",
                                  CONFIGS / "fig05_four_channel_noise.yaml",
                                  CONFIGS / "fig14_scattering_pf_free_sine.yaml"], ids=lambda p: p.stem)
def test_signal_count_is_what_the_trace_holds(path):
    exp = config.load(path, ["sim.duration=0.05"])
    est = resources.estimate(exp)
    result = Simulation(exp).run()
    assert est.signals == len(result.signals)
    assert est.trace_bytes == est.steps * est.signals * 8 == sum(v.nbytes for v in result.signals.values())


def _held(build) -> int:
    """Bytes ``build()``'s result still holds once built (tracemalloc's current memory, temporaries freed)."""
    tracemalloc.start()
    try:
        kept = build()
        return tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
        del kept


def test_ring_buffer_constants_match_the_allocations():
    """The rings the engine's lines keep, against the estimate's constant (two independent forms): the run
    with a 200 000-sample delay each way peaks above the same run without delay by both rings (2 x 200 001
    slots of a 4-value packet), and the estimate's delay_line_bytes says the same to 1 %."""
    n = 200_000
    short = ["sim.duration=0.05"]
    exp = config.load(PP, short + [f"channel.delay={n}"])
    growth = _peak(exp) - _peak(config.load(PP, short + ["channel.delay=0"]))
    none = config.load(PP, short + ["channel.delay=0"])
    est = resources.estimate(exp).delay_line_bytes - resources.estimate(none).delay_line_bytes
    assert growth == pytest.approx(2 * resources.RING_BYTES_PER_VALUE * 4 * n, rel=0.01)
    assert est == pytest.approx(growth, rel=0.01)


def test_network_schedule_constants_match_what_a_line_holds():
    """A jittery FIFO line of N packets keeps its schedule (ptr, src), its loss flags and the age signal:
    NETWORK_BYTES_PER_SAMPLE + TRACE_BYTES_PER_VALUE per packet (the draws and the schedule's temporaries
    are freed)."""
    n = 200_000
    cfg = config.ChannelConfig.model_validate({"delay": 3, "jitter": {"type": "uniform", "max": 4}, "reorder": False})
    import numpy as np

    held = _held(lambda: channel.create(cfg, direction="ms", delay=3, latency=0, steps=n,
                                        rng=np.random.default_rng(0)))
    expected = n * (resources.NETWORK_BYTES_PER_SAMPLE + resources.TRACE_BYTES_PER_VALUE)
    assert held == pytest.approx(expected, rel=0.01)


def test_estimate_bounds_a_coupling_with_signals():
    """A coupling that records signals (tests/echo_coupling.py: 3) gets them written into its final tables:
    the estimate, told about that coupling, counts them and still bounds the measured peak within a factor
    of two."""
    from echo_coupling import echo_spec, run_with

    exp = config.load(FIG3, ["sim.duration=12"])
    echo = echo_spec()
    est = resources.estimate(exp, coupling=echo)
    run_with(Simulation(config.load(FIG3, ["sim.duration=0.01"])), echo)  # warm-up (compiles the echo laws)
    tracemalloc.start()
    try:
        result = run_with(Simulation(exp), echo)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert est.signals == len(result.signals) and est.trace_bytes == sum(v.nbytes for v in result.signals.values())
    assert peak <= est.run_bytes <= 2 * peak, (est.run_bytes, peak)
    plain = resources.estimate(exp)
    assert est.signals == plain.signals + 3


def test_chunk_is_the_simulators():
    from teleop_mj.core import loop as sim

    assert resources.CHUNK == sim.CHUNK


def test_available_memory_is_checked_with_the_same_estimate(monkeypatch):
    """The simulator's one check also refuses a run whose own part exceeds the memory available now:
    exactly at it accepted, a byte over refused, one line naming the key that makes the run large."""
    exp = config.load(FIG3, ["sim.duration=30"])
    need = resources.estimate(exp).run_bytes
    monkeypatch.setattr(resources, "available_memory", lambda: need)
    assert Simulation(exp).estimate.run_bytes == need
    assert resources.check(exp).run_bytes == need  # validate and sweep plans: the limit only
    monkeypatch.setattr(resources, "available_memory", lambda: need - 1)
    with pytest.raises(ConfigError, match=r"^sim\.duration: 30 s at sim\.dt = 0\.001 s is 3e\+04 steps, ~0\.0\d+ GiB, "
                                          r"only 0\.0\d+ GiB of memory is available$"):
        Simulation(exp)
    delayed = config.load(FIG3, ["channel.delay=2000000"])
    monkeypatch.setattr(resources, "available_memory", lambda: 10 << 20)
    # the engine's rings: 2 x 2 000 001 slots of a 4-value packet, 8 B each, ~0.14 GiB with the margin
    with pytest.raises(ConfigError, match=r"^channel\.delay: a delay line of 2000000 samples makes the run need "
                                          r"~0\.1[34]\d* GiB, only 0\.00977 GiB of memory is available$"):
        Simulation(delayed)
    monkeypatch.setattr(resources, "available_memory", lambda: None)  # unknown: only the limit applies
    assert Simulation(exp).estimate.run_bytes == need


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
    data = config.loading._resolve_extends(PP)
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


# ------------------------------------------------------------------------------------------------------
# 13.3 Output paths: checked before the work, nothing written where the user did not ask


def _no_work(monkeypatch) -> None:
    """Make any simulation fail loudly: a refused --out must be refused before it."""
    def boom(*a, **k):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(Simulation, "run", boom)


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("mine")
    return f


@pytest.mark.parametrize("command", [
    ["run", str(FIG3)],
    ["sweep", str(PP), "--grid", "channel.delay=0,1", "--workers", "1"],
    ["hybrid", str(FIG3)],
    ["estimate", "/nonexistent/motor.npz"],   # the input is read after --out is checked
    ["identify", "/nonexistent/motor.npz"],
    ["plot", "/nonexistent/run"],
    ["gallery", "--only", "fig03"],
])
@pytest.mark.parametrize("where", ["file", "under_file", "dev_null"])
def test_every_command_refuses_an_unwritable_out_before_working(command, where, a_file, tmp_path, monkeypatch,
                                                                capsys):
    _no_work(monkeypatch)
    out = {"file": a_file, "under_file": a_file / "sub", "dev_null": Path("/dev/null")}[where]
    assert main([*command, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--out {out}: " in err[0], err
    assert "is not a directory" in err[0] or "exists and is not a directory" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] and a_file.read_text() == "mine"


def test_map_refuses_a_png_path_under_a_file(a_file, tmp_path, capsys):
    assert main(["map", str(tmp_path / "nosweep"), "--x", "a", "--y", "b", "--out", str(a_file / "m.png")]) == 2
    assert f"--out {a_file}: exists and is not a directory" in capsys.readouterr().err


def test_empty_out_is_refused_and_the_current_folder_untouched(tmp_path: Path, monkeypatch, capsys):
    (tmp_path / "config.yaml").write_text("mine\n")
    monkeypatch.chdir(tmp_path)
    _no_work(monkeypatch)
    for command in (["run", str(FIG3)], ["sweep", str(PP), "--grid", "channel.delay=0,1"], ["hybrid", str(FIG3)]):
        with pytest.raises(SystemExit) as exc:
            main([*command, "--out", ""])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "argument --out: empty path (an unset shell variable?)" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]
    assert (tmp_path / "config.yaml").read_text() == "mine\n"


def test_empty_map_out_is_refused_naming_a_png_file(tmp_path: Path, capsys):
    """map's --out is a file: the empty-path hint asks for the PNG, not for a directory (``--out .`` would
    then be refused as a directory)."""
    with pytest.raises(SystemExit) as exc:
        main(["map", str(tmp_path), "--x", "a", "--y", "b", "--out", ""])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --out: empty path" in err[0] and "give the PNG file" in err[0], err


def _mount_tmpfs(path: Path, options: str) -> None:
    path.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.decode().strip()})")


@pytest.fixture
def small_fs(tmp_path: Path):
    """A 1 MiB file system (tmpfs), unmounted afterwards."""
    mnt = tmp_path / "small"
    _mount_tmpfs(mnt, "size=1m")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


@pytest.fixture
def read_only_fs(tmp_path: Path):
    mnt = tmp_path / "ro"
    _mount_tmpfs(mnt, "ro,size=1m")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_read_only_place_is_refused_before_the_run(read_only_fs: Path, monkeypatch, capsys):
    _no_work(monkeypatch)
    assert main(["run", str(FIG3), "--out", str(read_only_fs / "x")]) == 2
    assert f"cannot write in {read_only_fs} (Read-only file system)" in capsys.readouterr().err


def test_too_little_free_space_is_refused_before_the_run(small_fs: Path, monkeypatch, capsys):
    """fig03 for 20 s writes ~5.6 MB (1.6 MB of trace, 4 MB of recording): it cannot fit in 1 MiB."""
    exp = config.load(FIG3)
    est = resources.estimate(exp)
    assert 5.0e6 < est.output_bytes() < 6.5e6  # the measured 5.67 MB
    _no_work(monkeypatch)
    assert main(["run", str(FIG3), "--out", str(small_fs / "x")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not enough space, the outputs need ~5." in err[0] and "1 MB are free" in err[0]
    assert not any(small_fs.iterdir())


@pytest.mark.parametrize("rrd", [True, False])
def test_disk_filling_while_writing_is_one_line_and_leaves_nothing(small_fs: Path, rrd, tmp_path: Path):
    """The free-space check passed (another writer filled the disk meanwhile): numpy's ENOSPC and Rerun's
    file-writer failure both become one line, exit 1, and the file system is left empty. In a process of
    its own, as the CLI runs (Rerun's failed file sink keeps its file open until the process ends)."""
    import os

    driver = tmp_path / "driver.py"
    driver.write_text("import sys\nimport teleop_mj.cli.commands.run as run_cmd\n"
                      "run_cmd.check_free_space = lambda *a, **k: None  # as if the disk filled after the check\n"
                      "from teleop_mj.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    args = ["run", str(FIG3), "--set", "sim.duration=5" if rrd else "sim.duration=20", "--out", str(small_fs / "x")]
    try:
        proc = subprocess.run([sys.executable, str(driver), *args, *([] if rrd else ["--no-rrd"])],
                              capture_output=True, text=True, timeout=150, env={**os.environ, **ENV})
    except subprocess.TimeoutExpired as exc:
        # Seen once in a clean-clone CI run, not in 26 runs by hand: Rerun's file sink logs its ENOSPC and
        # then never returns, in a flush that has a timeout (recording.FLUSH_TIMEOUT) or past it. A fault of
        # the writer, not of this code path: recorded as such rather than hidden.
        if rrd and b"No space left on device" in (exc.stderr or b""):
            pytest.xfail("Rerun's file sink hung after a full disk (rare; see recording.FLUSH_TIMEOUT)")
        raise
    assert proc.returncode == 1, proc.stderr
    ours = [line for line in proc.stderr.splitlines() if line.startswith("teleop-mj")]
    assert ours == [f"teleop-mj: error: {small_fs / 'x'}: no space left on device while writing; the directory is "
                    "left as it was (free some space and run again)"], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not any(small_fs.iterdir())


def test_enospc_keeps_an_existing_directory_as_it_was(tmp_path: Path, monkeypatch, capsys):
    import errno

    import numpy as np

    out = tmp_path / "old"
    assert main(["run", str(FIG3), "--set", "sim.duration=0.2", "--out", str(out), "--no-rrd", "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    assert main(["run", str(FIG3), "--set", "sim.duration=0.3", "--out", str(out), "--no-rrd"]) == 1
    assert "no space left on device while writing" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]  # no staging folder, no lock file


# ------------------------------------------------------------------------------------------------------
# 13.4 Exit codes: unknown names are errors, a sweep in which nothing succeeded failed


def test_compare_refuses_an_unknown_metric_before_the_runs(monkeypatch, capsys):
    from teleop_mj.cli.commands import compare

    calls = []
    real = compare.known_metrics
    monkeypatch.setattr(compare, "known_metrics", lambda exps: calls.append(len(exps)) or real(exps))
    configs = [str(FIG3), str(CONFIGS / "fig27_two_layer_pf_contact_sine.yaml")]
    assert main(["compare", *configs, "--metrics", "stable,min_tank_m,contact_force_rmes"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--metrics: unknown metric 'contact_force_rmes'" in err[0]
    assert "min_tank_m" in err[0].split("known:")[1]  # the two-layer config's own metrics are known
    assert calls == [2]
    # A metric that only one of the configs reports is known: its cell is empty for the other.
    assert main(["compare", *configs, "--set", "sim.duration=0.5", "--metrics", "stable,min_tank_m"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows[2].startswith("| fig03_four_channel_contact_sine | four_channel | yes | – |")


@pytest.mark.parametrize("names", ["", " , ,"])
def test_compare_refuses_an_empty_metric_list(capsys, names):
    """``--metrics ""`` (an unset shell variable) is an error naming the option, before any run: it printed
    a table with one empty column and exited 0."""
    assert main(["compare", str(FIG3), "--metrics", names]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and "--metrics: no metric name" in captured.err


def test_the_probe_reports_the_metric_names_of_the_full_run():
    """Which metrics a run reports does not depend on its length (the probe's premise), for every
    architecture of the registry."""
    from teleop_mj.cli.commands.compare import known_metrics
    from teleop_mj.core import couplings
    from teleop_mj.core.loop import simulate

    for name in couplings.registered():
        exp = config.load(FIG3, [f"architecture={{type: {name}}}", "channel.delay=10", "sim.duration=0.3"])
        assert known_metrics([exp]) == set(simulate(exp).metrics), name


def test_sweep_exit_codes_and_failure_counts(tmp_path: Path, capsys):
    base = ["--set", "sim.duration=0.05", "--workers", "1", "--quiet"]

    def sweep(values: str, out: str) -> tuple[int, list[str], str]:
        code = main(["sweep", str(PP), "--grid", f"master.mass={values}", *base, "--out", str(tmp_path / out)])
        captured = capsys.readouterr()
        return code, captured.err.strip().splitlines(), captured.out

    code, err, out = sweep("-1,-2", "all")
    assert code == 1 and len(err) == 1 and out == ""
    assert err[0].startswith("teleop-mj: error: sweep: all 2 points failed (first error: master.mass: Input should "
                             "be greater than 0 (got -1)); see ") and str(tmp_path / "all" / "results.csv") in err[0]
    code, err, out = sweep("-1,0.5,2", "some")
    assert code == 0 and out == ""
    assert err == [f"teleop-mj: warning: sweep: 1 of 3 points failed (the error column of "
                   f"{tmp_path / 'some' / 'results.csv'})"]
    assert sweep("0.5,2", "none") == (0, [], "")
    code, err, _ = sweep("-1,-2", "all")  # resumed with nothing left to run, it still failed
    assert code == 1 and "all 2 points failed" in err[0]


# ------------------------------------------------------------------------------------------------------
# 13.5 Faults, with real signals and processes


def _popen(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.Popen:
    import os

    return subprocess.Popen([sys.executable, "-m", "teleop_mj.cli", *args], cwd=cwd or ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env or {**os.environ, **ENV})


def _wait_for(predicate, timeout: float, what: str, proc: subprocess.Popen | None = None):
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.002)
    raise AssertionError(f"timed out waiting for {what}" + (f" ({proc.communicate()})" if proc else ""))


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.add(child)
            todo.append(child)
    return out


def _at_least(n: int, pids: set[int]) -> set[int] | None:
    return pids if len(pids) >= n else None


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_sigterm_while_writing_removes_the_staging_folder(tmp_path: Path):
    import signal

    out = tmp_path / "out"
    # long enough that a loaded machine cannot finish it between the first staged file (the recording, opened
    # when the run starts: it is written during the loop) and the signal
    proc = _popen("run", str(FIG3), "--set", "sim.duration=2000", "--out", str(out), "--quiet")
    staging = _wait_for(lambda: [p for p in tmp_path.iterdir() if p.name.startswith(".out.staging-")], 120,
                        "the staging folder", proc)
    assert staging[0].name.startswith(f".out.staging-{proc.pid}-")  # the owner is in the name
    _wait_for(lambda: any(staging[0].iterdir()), 60, "the first staged file", proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and err.strip() == "teleop-mj: terminated", err
    assert not any(tmp_path.iterdir())  # no staging folder, no output folder, no lock file


def test_staging_folders_of_dead_processes_are_removed_by_the_next_run(tmp_path: Path):
    import os

    from teleop_mj.io import outputs

    dead = subprocess.Popen(["true"])
    dead.wait()
    me = os.getpid()
    stale = tmp_path / f".out.staging-{dead.pid}-{outputs._start_time(me)}.abcd1234"
    reused = tmp_path / f".out.staging-{me}-{outputs._start_time(me) + 1}.abcd1234"  # our pid, another start
    live = tmp_path / f".out.staging-{me}-{outputs._start_time(me)}.efgh5678"
    other = tmp_path / f".other.staging-{dead.pid}-1.abcd1234"  # another output's: not ours to judge
    users = tmp_path / ".out.mine"
    for d in (stale, reused, live, other, users):
        d.mkdir()
        (d / "trace.npz").write_bytes(b"x" * 1000)
    assert sorted(outputs.stale_staging(tmp_path / "out")) == sorted([stale, reused])
    with outputs.staged(tmp_path / "out") as tmp:
        (tmp / "a.txt").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name, users.name, "out"])
    assert (tmp_path / "out" / "a.txt").read_text() == "new"


def test_a_second_run_or_sweep_into_a_locked_out_is_refused(tmp_path: Path):
    import os

    from teleop_mj.io import outputs

    out = tmp_path / "out"
    with outputs.claimed(out):
        for command in (["run", str(FIG3), "--set", "sim.duration=0.1"],
                        ["sweep", str(PP), "--grid", "channel.delay=0,1", "--set", "sim.duration=0.1"]):
            proc = _cli(*command, "--out", str(out))
            _one_line(proc, 1, f"--out {out}: in use by another teleop-mj process (pid {os.getpid()})")
        assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock"]
    assert not any(tmp_path.iterdir())  # released and removed
    # A lock file left by a killed process (the kernel dropped its lock) does not block.
    (tmp_path / ".out.lock").write_text("999999\n")
    assert main(["run", str(FIG3), "--set", "sim.duration=0.1", "--out", str(out), "--no-rrd", "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_two_sweeps_into_one_out_at_once_and_sigterm_stops_the_first(tmp_path: Path):
    import signal

    out = tmp_path / "out"
    # 2000 points of 10 s: ~10 s on the lockstep engine (200 points/s on 2 workers), stopped long before
    sweep = ["sweep", str(PP), "--grid", "channel.delay=0:1999:2000", "--set", "sim.duration=10", "--workers", "2",
             "--out", str(out), "--quiet"]
    first = _popen(*sweep)
    _wait_for(lambda: (out / "results.csv").exists(), 60, "the first sweep to start", first)
    second = _cli(*sweep)
    assert first.poll() is None, "the first sweep ended too early for the test"
    _one_line(second, 1, f"in use by another teleop-mj process (pid {first.pid})")
    family = _descendants(first.pid)
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 143 and err.strip() == "teleop-mj: terminated", err
    rows = (out / "results.csv").read_text().splitlines()
    assert 1 < len(rows) < 2001 and all(r.count(",") == rows[0].count(",") for r in rows)  # complete rows only
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the lock is gone
    _wait_for(lambda: not any(_alive(p) for p in family) or None, 20, "the workers to exit")


def test_killing_a_sweep_stops_its_fork_server_and_workers(tmp_path: Path):
    import signal

    proc = _popen("sweep", str(PP), "--grid", "channel.delay=0:1999:2000", "--set", "sim.duration=3", "--workers", "2",
                  "--out", str(tmp_path / "out"), "--quiet")  # ~4 s on the lockstep engine, killed long before
    # The fork server, the resource tracker and both workers (children of the fork server).
    family = _wait_for(lambda: _at_least(4, _descendants(proc.pid)), 60, "the workers", proc)
    _wait_for(lambda: (tmp_path / "out" / "results.csv").exists(), 60, "a first row", proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    _wait_for(lambda: not any(_alive(p) for p in family) or None, 20, "the fork server and the workers to exit")


def test_workers_never_import_the_working_folder(tmp_path: Path):
    """A user's concurrent.py or numpy.py in the working folder: the parent (run as an installed script
    is, from a file outside that folder) and the workers import the real modules, not the user's."""
    import os

    work = tmp_path / "work"
    work.mkdir()
    (work / "concurrent.py").write_text("raise SystemExit('the user file concurrent.py was imported')\n")
    (work / "numpy.py").write_text("raise SystemExit('the user file numpy.py was imported')\n")
    script = tmp_path / "bin" / "teleop-mj"
    script.parent.mkdir()
    script.write_text(f"import sys\nsys.path.insert(1, {str(ROOT)!r})\nfrom teleop_mj.cli import main\n"
                      "if __name__ == '__main__':  # as pip writes console scripts\n    sys.exit(main())\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSAFEPATH")}
    proc = subprocess.run([sys.executable, str(script), "sweep", str(PP), "--grid", "channel.delay=0,1,2,3",
                           "--set", "sim.duration=0.2", "--workers", "2", "--out", "out", "--quiet"],
                          cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "user file" not in proc.stderr, proc.stderr
    rows = (work / "out" / "results.csv").read_text().splitlines()
    assert len(rows) == 5 and all(r.endswith(",") for r in rows[1:])  # every error cell empty
