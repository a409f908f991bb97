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
from teleop_mj.motor import dc_motor as dm
from teleop_mj.cli.commands.estimate import ESTIMATOR_NAMES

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
    from teleop_mj.apps import motor_estimate  # where estimate() looks write_rrd up (the command only parses and prints)

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(motor_estimate, "write_rrd", broken)  # a failure half-way through writing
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


# ------------------------------------------------------------------------------------------ issue 12.3: defaults


@pytest.fixture(scope="module")
def untuned_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A MuJoCo motor nobody tuned the defaults for (k = 4.1, tau = 0.27 s), 500 Hz, 12 s, encoder + noise."""
    rng = np.random.default_rng(27)
    volts = dm.random_steps(6000, dt=2e-3, amplitude=2.5, hold_s=0.5, rng=rng)
    rec = dm.simulate_dc_motor(volts, dt=2e-3, parameters=dm.DCMotorParameters(k=4.1, tau=0.27), noise_std=1e-5,
                               rng=rng)
    path = tmp_path_factory.mktemp("untuned") / "untuned.npz"
    np.savez(path, **rec.as_arrays())
    return path


def test_identify_defaults_recover_an_untuned_motor_and_the_seed_preset_is_flagged(
        main, untuned_npz: Path, tmp_path: Path, capsys) -> None:
    assert main(["identify", str(untuned_npz), "--out", str(tmp_path / "d")]) == 0
    report = json.loads((tmp_path / "d" / "identification.json").read_text())
    assert report["preset"] == "consistent"
    pre = report["preprocessing"]
    assert pre["estimator"] == "rts" and pre["cutoff_hz"] == 5.0 and pre["voltage_timing"] == "hold"
    assert pre["r_from_quantisation"] is True and pre["r"] == pytest.approx((2 * np.pi / 196608) ** 2 / 12, rel=1e-6)
    for method in ("ls", "rls"):
        assert report[method]["k"] == pytest.approx(4.1, rel=5e-4)
        assert report[method]["tau"] == pytest.approx(0.27, rel=5e-4)
        assert report[method]["valid"] is True
    assert not any(w.startswith(("ls:", "rls:")) for w in report["warnings"])
    capsys.readouterr()
    # the seed's pre-processing: far off on this motor, and it says so on stderr and in the json
    assert main(["identify", str(untuned_npz), "--preset", "seed", "--out", str(tmp_path / "s")]) == 0
    err = capsys.readouterr().err
    seed = json.loads((tmp_path / "s" / "identification.json").read_text())
    assert seed["preset"] == "seed" and seed["preprocessing"]["r"] == 1.0 and seed["preprocessing"]["cutoff_hz"] is None
    assert abs(seed["ls"]["k"] / 4.1 - 1) > 0.3 and seed["ls"]["valid"] is False
    assert any(w.startswith("ls: R^2 of V") for w in seed["warnings"])
    assert "teleop-mj: warning: ls: R^2 of V" in err and "Traceback" not in err
    # a preset field overridden on the command line
    assert main(["identify", str(untuned_npz), "--preset", "seed", "--estimator", "rts", "--r", "1e-10",
                 "--cutoff", "5", "--voltage-timing", "hold", "--out", str(tmp_path / "o")]) == 0
    over = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert over["preprocessing"]["estimator"] == "rts" and over["preprocessing"]["r"] == 1e-10
    assert over["ls"]["k"] == pytest.approx(4.1, rel=1e-3)


def _velocity_log(path: Path, *, k: float, tau: float) -> Path:
    """Velocity w(t) (two sines) and the V that makes tau w' + w = k V hold exactly, as a CSV."""
    t = np.arange(4000) * 1e-3
    w = 3 * np.sin(2 * np.pi * 0.7 * t) + np.sin(2 * np.pi * 2.3 * t)
    dw = 3 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t) + 2 * np.pi * 2.3 * np.cos(2 * np.pi * 2.3 * t)
    np.savetxt(path, np.column_stack([t, w, (tau * dw + w) / k]), delimiter=",", header="t,velocity,voltage",
               comments="")
    return path


@pytest.mark.parametrize(("k", "tau", "needle"), [(-2.0, 0.3, "ls: k = -2 <= 0"), (2.0, -0.3, "ls: tau = -0.3 s <= 0")])
def test_identify_flags_a_non_positive_k_or_tau(main, tmp_path: Path, capsys, k: float, tau: float, needle: str):
    log = _velocity_log(tmp_path / "w.csv", k=k, tau=tau)
    argv = ["identify", str(log), "--velocity", "velocity", "--voltage", "voltage", "--voltage-timing", "sample",
            "--cutoff", "none"]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 0
    report = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert report["ls"]["k"] == pytest.approx(k, rel=1e-3) and report["ls"]["tau"] == pytest.approx(tau, rel=1e-2)
    assert report["ls"]["valid"] is False and any(w.startswith(needle) for w in report["warnings"]), report["warnings"]
    assert f"teleop-mj: warning: {needle}" in capsys.readouterr().err
    # the same data with a positive k and tau: nothing to flag for LS
    log = _velocity_log(tmp_path / "ok.csv", k=abs(k), tau=abs(tau))
    assert main(argv[:1] + [str(log)] + argv[2:] + ["--out", str(tmp_path / "ok")]) == 0
    assert json.loads((tmp_path / "ok" / "identification.json").read_text())["ls"]["valid"] is True


def test_identify_on_a_constant_voltage_is_no_excitation(main, tmp_path: Path, capsys) -> None:
    t = np.arange(1000) * 1e-3
    log = tmp_path / "const.csv"  # the motor turns, the voltage never changes: k and tau cannot be separated
    np.savetxt(log, np.column_stack([t, 2.0 * t + 0.1, np.full_like(t, 1.5)]), delimiter=",",
               header="t,position,voltage", comments="")
    _assert_exit_2_one_line(main, ["identify", str(log), "--out", str(tmp_path / "o")], capsys,
                            "no excitation: column 'voltage' is constant (1.5 V)", tmp_path / "o")


@pytest.mark.parametrize("argv", [["--preset", "tuned"], ["--cutoff", "fast"], ["--voltage-timing", "late"]])
def test_identify_unknown_preset_or_option_value_exits_2(main, motor_npz: Path, tmp_path: Path, capsys, argv) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["identify", str(motor_npz), *argv, "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and argv[0] in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_identify_cutoff_none_and_short_logs_are_not_trimmed_away(main, motor_npz: Path, tmp_path: Path) -> None:
    assert main(["identify", str(motor_npz), "--cutoff", "none", "--out", str(tmp_path / "n")]) == 0
    report = json.loads((tmp_path / "n" / "identification.json").read_text())
    assert report["preprocessing"]["cutoff_hz"] is None and "Butterworth" not in report["regressors"]
    assert main(["identify", str(motor_npz), "--out", str(tmp_path / "d")]) == 0
    report = json.loads((tmp_path / "d" / "identification.json").read_text())
    assert "500 samples (0.5 s) dropped at each end" in report["regressors"]  # 2.5 / 5 Hz at 1 kHz
    assert report["preprocessing"]["trimmed_samples_each_end"] == 500 and report["samples"] == 3000


# ------------------------------------------------------------------------------------------ issue 13.2: input faults


def _faulty_inputs(tmp: Path, good: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, what the one-line message must say)."""
    data = dict(np.load(good))
    raw = good.read_bytes()
    out: dict[str, tuple[Path, str]] = {}

    def npz(name: str, needle: str, **cols) -> None:
        np.savez(tmp / f"{name}.npz", **{**data, **cols})
        out[name] = (tmp / f"{name}.npz", needle)

    (tmp / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    out["truncated"] = (tmp / "truncated.npz", "truncated or corrupt .npz")
    (tmp / "random.npz").write_bytes(np.random.default_rng(3).bytes(3000))
    out["random"] = (tmp / "random.npz", "not an .npz archive")
    np.savez_compressed(tmp / "packed.npz", **data)
    packed = bytearray((tmp / "packed.npz").read_bytes())
    packed[2000:2100] = bytes(b ^ 0xFF for b in packed[2000:2100])
    (tmp / "corrupt.npz").write_bytes(bytes(packed))
    out["corrupt"] = (tmp / "corrupt.npz", "truncated or corrupt .npz")
    npz("time_1e-300", "gives sample time 1e-303 s, outside", t=data["t"] * 1e-300)  # was a LinAlgError
    npz("time_1e300", "outside [1e-09, 1e+06] s", t=data["t"] * 1e300)
    npz("nan_row", "column 't' has NaN/inf at row 100", **{k: np.r_[v[:100], np.nan, v[101:]] for k, v in data.items()})
    npz("one_row", "too few samples (1)", **{k: v[:1] for k, v in data.items()})
    npz("unsorted", "column 't' is not strictly increasing at row 1", t=data["t"][::-1])
    repeated = data["t"].copy()
    repeated[500] = repeated[499]
    npz("repeated", "column 't' is not strictly increasing at row 500", t=repeated)
    npz("text_column", "column 'position' is not numeric (<U",
        position=np.array([f"{v:.6f}" for v in data["position"]]))
    npz("complex_column", "column 'position' is not numeric (complex128", position=data["position"] + 1j)
    npz("huge_values", "column 'position' has values up to", position=data["position"] * 1e300)
    cells = "".join(f"{i * 1e-3},{i * 1e-4},{'x1' if i == 7 else 1.0}\n" for i in range(100))
    csv_text = "t,position,voltage\n" + cells
    (tmp / "text_cell.csv").write_text(csv_text)
    out["text_cell"] = (tmp / "text_cell.csv", "cannot parse numbers (could not convert string 'x1'")
    return out


FAULTS = ("truncated", "random", "corrupt", "time_1e-300", "time_1e300", "nan_row", "one_row", "unsorted",
          "repeated", "text_column", "complex_column", "huge_values", "text_cell")


@pytest.mark.parametrize("command", ["estimate", "identify"])
@pytest.mark.parametrize("fault", FAULTS)
def test_faulty_log_exits_2_with_one_line(main, motor_npz: Path, tmp_path: Path, capsys, command: str,
                                          fault: str) -> None:
    path, needle = _faulty_inputs(tmp_path, motor_npz)[fault]
    out = tmp_path / "o"
    with _no_warnings():
        _assert_exit_2_one_line(main, [command, str(path), "--out", str(out)], capsys, needle, out)


class _no_warnings:
    """Fail on any Python warning (a ComplexWarning or RuntimeWarning would be a second stderr line)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


def test_a_bom_and_an_unused_text_column_are_fine(main, motor_npz: Path, tmp_path: Path) -> None:
    data = dict(np.load(motor_npz))
    np.savez(tmp_path / "notes.npz", **data, note=np.array(["a", "b"]))  # not selected: not an error
    assert main(["identify", str(tmp_path / "notes.npz"), "--out", str(tmp_path / "a")]) == 0
    log = tmp_path / "bom.csv"
    rows = "".join(f"{float(t)!r},{float(p)!r},{float(v)!r}\n" for t, p, v in zip(data["t"], data["position"],
                                                                                 data["voltage"]))
    log.write_text("t,position,voltage\n" + rows, encoding="utf-8-sig")
    assert main(["identify", str(log), "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "identification.json").read_text())["ls"]
    b = json.loads((tmp_path / "b" / "identification.json").read_text())["ls"]
    assert a["k"] == pytest.approx(b["k"], rel=1e-12)
