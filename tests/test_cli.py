"""The command line: outputs, the recording read back, exit codes, nothing half-written."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.cli import main
from conftest import CONFIGS, rrd_verify

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"


def _scalars(rrd: Path) -> dict[str, np.ndarray]:
    """entity path -> logged scalar column (sorted by sim_time), read back with the chunk reader."""
    import rerun.chunk as rc

    out: dict[str, list] = {}
    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "Scalars:scalars" not in names:
            continue
        t = np.asarray(rb.column("sim_time").cast("int64").to_numpy())
        v = np.array([x[0] for x in rb.column("Scalars:scalars").to_pylist()])
        out.setdefault(chunk.entity_path, []).append((t, v))
    res = {}
    for ent, parts in out.items():
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        res[ent] = v[np.argsort(t, kind="stable")]
    return res


def _static_text(rrd: Path, entity: str) -> str:
    import rerun.chunk as rc

    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        if chunk.entity_path == entity:
            rb = chunk.to_record_batch()
            if "TextDocument:text" in rb.schema.names:
                return rb.column("TextDocument:text").to_pylist()[0][0]
    raise AssertionError(f"no text document at {entity}")


def test_run_writes_the_contract_files_and_a_verified_recording(tmp_path: Path, capsys):
    out = tmp_path / "fig3"
    assert main(["run", str(FIG3), "--set", "sim.duration=3", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.yaml", "metrics.json", "recording.rrd", "trace.npz"]
    assert "contact_force_rmse" in capsys.readouterr().out

    trace = np.load(out / "trace.npz")
    for sig in ("t", "x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s", "x_ref"):
        assert trace[sig].shape == (3000,)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("contact_force_rmse", "position_rmse", "max_penetration", "contact_samples", "stable", "steps",
                "us_per_step"):
        assert key in metrics
    resolved = config.load(out / "config.yaml")
    assert resolved.sim.duration == 3.0 and resolved.architecture.type == "four_channel"

    verify = rrd_verify(out / "recording.rrd")
    assert verify.returncode == 0, verify.stderr
    logged = _scalars(out / "recording.rrd")
    np.testing.assert_array_equal(logged["/plots/position/x_m"], trace["x_m"])
    np.testing.assert_array_equal(logged["/plots/force/f_e"], trace["f_e"])
    np.testing.assert_array_equal(logged["/plots/position/x_ref"], trace["x_ref"])
    assert "architecture:" in _static_text(out / "recording.rrd", "/config")


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--set", "master.mass=-1"], "master.mass"),
        (["--set", "channel.delay=-3"], "channel.delay"),
        (["--set", "architecture.type=nope"], "architecture.type"),
        (["--set", "nonsense"], "KEY=VALUE"),
    ],
)
def test_bad_config_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, args, needle):
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "run", str(FIG3), "--out", str(out), *args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()
    assert not any(tmp_path.iterdir())


def test_missing_config_file_exits_2(tmp_path: Path, capsys):
    assert main(["run", str(tmp_path / "absent.yaml")]) == 2
    assert "no such config file" in capsys.readouterr().err


def test_diverged_run_is_a_result(tmp_path: Path):
    out = tmp_path / "div"
    assert main(["run", str(FIG3), "--set", "architecture.gamma=1.0", "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stable"] is False and "diverged" in metrics["reason"]
    assert rrd_verify(out / "recording.rrd").returncode == 0


def test_failure_while_writing_leaves_no_partial_directory(tmp_path: Path, monkeypatch):
    """The recording's sender thread fails while the run streams it (as a full disk makes the SDK's writer
    fail): the error comes out of ``run`` and nothing is left, neither DIR nor its staging folder."""
    import teleop_mj.output.recording as recording

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(recording.RecordingWriter, "_send_to", boom)
    out = tmp_path / "partial"
    with pytest.raises(RuntimeError, match="disk full"):
        main(["run", str(FIG3), "--set", "sim.duration=0.5", "--out", str(out)])
    assert not out.exists() and not any(tmp_path.iterdir())


def test_validate(capsys):
    assert main(["validate", str(FIG3)]) == 0
    assert main(["validate", str(FIG3), "--set", "sim.dt=0"]) == 2
    assert "sim.dt" in capsys.readouterr().err


def test_rerun_into_the_same_directory_leaves_no_stale_output(tmp_path: Path):
    out = tmp_path / "same"
    (out).mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["run", str(FIG3), "--set", "sim.duration=0.5", "--out", str(out), "--quiet"]) == 0
    assert (out / "recording.rrd").exists()
    assert main(["run", str(CONFIGS / "pp_contact_sine.yaml"), "--set", "sim.duration=0.5", "--out", str(out),
                 "--no-rrd", "--quiet"]) == 0
    assert not (out / "recording.rrd").exists()  # it belonged to the first run
    assert (out / "notes.txt").read_text() == "mine"
    assert config.load(out / "config.yaml").architecture.type == "pp"


def test_lossy_channel_without_delay_really_loses_packets():
    """A zero-delay lossy channel must not take the loop's pass-through shortcut."""
    from teleop_mj.core.loop import simulate

    clean = simulate(config.load(FIG3, ["sim.duration=2"]))
    lossy = simulate(config.load(FIG3, ["sim.duration=2", "channel.loss=0.5"]))
    assert not np.array_equal(clean.signals["tau_s"], lossy.signals["tau_s"])


def test_validate_reads_the_delay_trace(tmp_path: Path):
    assert main(["validate", str(FIG3), "--set", "channel.jitter={type: trace, file: /nonexistent.txt}"]) == 2


def test_model_compile_errors_are_config_errors(tmp_path: Path):
    assert main(["run", str(FIG3), "--set", "environment.position=1e300", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_the_contract_names_exactly_the_commands_that_take_quiet():
    """docs/contract.md said every command takes --quiet; eight did not. It now lists them: the list and
    the parsers agree."""
    import re

    from teleop_mj.cli import COMMANDS, build_parser

    takes = set()
    for module in COMMANDS:
        sub = next(a for a in build_parser(module)._actions if a.dest == "command")
        (name, parser), = sub.choices.items()
        if any("--quiet" in a.option_strings for a in parser._actions):
            takes.add(name)
    text = (CONFIGS.parent / "docs" / "contract.md").read_text()
    sentence = re.search(r"^(.*?) also take `--quiet`", text, re.M | re.S).group(1).split("\n")[-1]
    assert set(re.findall(r"`([a-z-]+)`", sentence)) == takes, (sentence, takes)
