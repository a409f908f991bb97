"""The ``estimate`` and ``identify`` commands, called through ``teleop_mj.cli.main``."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import cli
from teleop_mj import dc_motor as dm
from teleop_mj.commands.estimate import ESTIMATOR_NAMES

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture
def main():
    return cli.main


@pytest.fixture(scope="module")
def motor_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rng = np.random.default_rng(11)
    volts = dm.random_steps(3000, dt=1e-3, amplitude=2.0, hold_s=0.4, rng=rng)
    rec = dm.simulate_dc_motor(volts, dt=1e-3, noise_std=1e-4, rng=rng)
    path = tmp_path_factory.mktemp("data") / "motor.npz"
    np.savez(path, **rec.as_arrays())
    return path


def test_estimate_writes_contract_columns_json_and_valid_rrd(main, motor_npz: Path, tmp_path: Path) -> None:
    out = tmp_path / "est"
    assert main(["estimate", str(motor_npz), "--r", "1e-8", "--out", str(out)]) == 0
    with (out / "estimates.csv").open() as fh:
        header = next(csv.reader(fh))
    expected = ["t"] + [f"{n}_{s}" for n in ("kf", "kf_ss", "kp", "kp_ss", "rts", "euler_lpf")
                        for s in ("position", "velocity", "acceleration")]
    assert header == expected and tuple(ESTIMATOR_NAMES) == ("kf", "kf_ss", "kp", "kp_ss", "rts", "euler_lpf")
    data = np.loadtxt(out / "estimates.csv", delimiter=",", skiprows=1)
    assert data.shape == (3000, 19)
    report = json.loads((out / "estimation.json").read_text())
    assert len(report["steady_state"]["gain"]) == 3 and report["steady_state"]["spectral_radius"] < 1
    rmse = report["rmse"]
    assert set(rmse) == set(ESTIMATOR_NAMES)
    assert rmse["rts"]["velocity"] < rmse["kf"]["velocity"] < rmse["euler_lpf"]["velocity"]
    assert sorted(p.name for p in out.iterdir()) == ["estimates.csv", "estimation.json", "estimation.rrd"]
    assert not list(tmp_path.glob(".est.*"))  # the staging directory is gone
    if RERUN.exists() or shutil.which("rerun"):
        exe = str(RERUN) if RERUN.exists() else shutil.which("rerun")
        res = subprocess.run([exe, "rrd", "verify", str(out / "estimation.rrd")], capture_output=True, text=True,
                             timeout=60)
        assert res.returncode == 0, res.stderr


def test_estimate_reference_gain_in_json(main, tmp_path: Path) -> None:
    t = np.arange(200) * 1e-3
    path = tmp_path / "pos.csv"
    np.savetxt(path, np.column_stack([t, 1 + np.sin(t)]), delimiter=",", header="t,position", comments="")
    assert main(["estimate", str(path), "--out", str(tmp_path / "o")]) == 0
    gain = json.loads((tmp_path / "o" / "estimation.json").read_text())["steady_state"]["gain"]
    np.testing.assert_allclose(gain, [0.0063046, 0.0199369, 0.0315229], atol=6e-8)
    assert "rmse" not in json.loads((tmp_path / "o" / "estimation.json").read_text())


def test_identify_writes_k_tau_fit_and_divergence_flag(main, motor_npz: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "id"
    argv = ["identify", str(motor_npz), "--estimator", "rts", "--r", "1e-8", "--cutoff", "5", "--out", str(out)]
    assert main(argv) == 0
    report = json.loads((out / "identification.json").read_text())
    for method in ("ls", "rls", "adaptive"):
        assert {"k", "tau", "r2", "nrmse"} <= set(report[method])
    assert report["ls"]["k"] == pytest.approx(15.226487, rel=0.01)
    assert report["ls"]["tau"] == pytest.approx(1.212946, rel=0.01)
    assert report["adaptive"]["diverged"] is False
    assert "ls" in capsys.readouterr().out
    # a gain far past the bound is reported, not hidden
    assert main(argv[:-2] + ["--gain", "1e4", "--out", str(tmp_path / "div")]) == 0
    adaptive = json.loads((tmp_path / "div" / "identification.json").read_text())["adaptive"]
    assert adaptive["diverged"] is True and adaptive["k"] is None and adaptive["violations"] > 0
    assert "DIVERGED" in capsys.readouterr().out


def _assert_exit_2_one_line(main, argv: list[str], capsys, needle: str, out: Path) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("command", ["estimate", "identify"])
def test_missing_column_exits_2(main, motor_npz: Path, tmp_path: Path, capsys, command: str) -> None:
    out = tmp_path / "o"
    _assert_exit_2_one_line(main, [command, str(motor_npz), "--position", "theta", "--out", str(out)], capsys,
                            "no column 'theta'", out)


@pytest.mark.parametrize("command", ["estimate", "identify"])
def test_nan_file_exits_2(main, tmp_path: Path, capsys, command: str) -> None:
    t = np.arange(50) * 1e-3
    pos = np.sin(t) + 1
    pos[17] = np.nan
    path = tmp_path / "nan.csv"
    np.savetxt(path, np.column_stack([t, pos, np.ones_like(t)]), delimiter=",", header="t,position,voltage",
               comments="")
    out = tmp_path / "o"
    _assert_exit_2_one_line(main, [command, str(path), "--out", str(out)], capsys,
                            "column 'position' has NaN/inf at row 17", out)


def test_too_few_samples_exits_2(main, tmp_path: Path, capsys) -> None:
    path = tmp_path / "short.csv"
    path.write_text("t,position\n0,1\n0.001,2\n0.002,3\n")
    out = tmp_path / "o"
    _assert_exit_2_one_line(main, ["estimate", str(path), "--out", str(out)], capsys, "too few samples", out)


def test_bad_option_exits_2(main, motor_npz: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    _assert_exit_2_one_line(main, ["identify", str(motor_npz), "--lam", "1.5", "--out", str(out)], capsys,
                            "--lam", out)
    _assert_exit_2_one_line(main, ["estimate", str(motor_npz), "--r", "0", "--out", str(out)], capsys, "--r", out)


def test_failed_write_leaves_previous_output_intact(main, motor_npz: Path, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "keep"
    out.mkdir()
    (out / "estimation.json").write_text("old")
    from teleop_mj.commands import estimate

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(estimate, "write_rrd", broken)  # a failure half-way through writing
    with pytest.raises(OSError):
        main(["estimate", str(motor_npz), "--out", str(out)])
    assert (out / "estimation.json").read_text() == "old" and sorted(p.name for p in out.iterdir()) == [
        "estimation.json"]
    assert not list(tmp_path.glob(".keep.*"))


def test_identify_on_a_motor_that_does_not_move_exits_2(main, tmp_path: Path, capsys) -> None:
    log = tmp_path / "still.csv"
    log.write_text("t,position,voltage\n" + "".join(f"{k * 1e-3},0.5,1.0\n" for k in range(400)))
    assert main(["identify", str(log), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not move" in err and not (tmp_path / "o").exists()
