"""``estimate --plot`` and ``identify --plot``: the seed's figures 7-13 as PNGs, on simulated motor data."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from teleop_mj.motor import dc_motor as dm  # noqa: E402
from teleop_mj.output import estimation_plots  # noqa: E402
from teleop_mj.apps import gallery
from teleop_mj.cli import main  # noqa: E402
from test_plotting import assert_picture  # noqa: E402

ESTIMATE_PNGS = [f"{stem}.png" for stem in estimation_plots.ESTIMATION_FIGURES]
IDENTIFY_PNGS = [f"{stem}.png" for stem in estimation_plots.IDENTIFICATION_FIGURES]


@pytest.fixture(scope="module")
def motor_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 s of the MuJoCo DC motor at 500 Hz (seed k, tau), quantised encoder: never the shared logs."""
    rng = np.random.default_rng(3)
    volts = dm.random_steps(3000, dt=2e-3, amplitude=2.0, hold_s=0.5, rng=rng)
    rec = dm.simulate_dc_motor(volts, dt=2e-3, noise_std=2e-5, rng=rng)
    path = tmp_path_factory.mktemp("data") / "motor.npz"
    np.savez(path, **rec.as_arrays())
    return path


def test_estimate_plot_writes_figures_7_to_9(motor_npz: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "est"
    assert main(["estimate", str(motor_npz), "--plot", "--out", str(out)]) == 0
    assert ESTIMATE_PNGS == ["fig07_kalman_filter.png", "fig08_kalman_predictor.png", "fig09_kalman_smoother.png"]
    for name in ESTIMATE_PNGS:
        assert_picture(out / name)
    printed = capsys.readouterr().out
    assert all(name in printed for name in ESTIMATE_PNGS)
    assert (out / "estimates.csv").is_file() and (out / "estimation.rrd").is_file()  # --plot only adds


def test_identify_plot_writes_figures_10_to_13_and_rls_forgetting(motor_npz: Path, tmp_path: Path) -> None:
    out = tmp_path / "id"
    argv = ["identify", str(motor_npz), "--estimator", "rts", "--r", "1e-8", "--cutoff", "5", "--gain", "0.054",
            "--reference", "15.226487", "1.212946", "--reference-name", "true", "--plot", "--out", str(out)]
    assert main(argv) == 0
    for name in IDENTIFY_PNGS:
        assert_picture(out / name)
    report = json.loads((out / "identification.json").read_text())
    assert report["rls_forgetting"]["lam"] == 0.999 and report["rls"]["lam"] == 1.0
    assert report["ls"]["k"] == pytest.approx(15.226487, rel=0.03)
    assert report["rls_forgetting"]["k"] == pytest.approx(15.226487, rel=0.1)


def test_identify_plot_reports_a_diverging_gradient_law(motor_npz: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "id"
    assert main(["identify", str(motor_npz), "--gain", "1e3", "--plot", "--out", str(out)]) == 0
    report = json.loads((out / "identification.json").read_text())
    assert report["adaptive"]["diverged"] is True and "step gain" in report["adaptive"]["reason"]
    assert "DIVERGED" in capsys.readouterr().out
    assert_picture(out / "fig12_adaptive.png")  # drawn up to where the estimates blew up


def test_plot_options_are_checked(motor_npz: Path, tmp_path: Path, capsys) -> None:
    assert main(["identify", str(motor_npz), "--forgetting", "1", "--plot", "--out", str(tmp_path / "o")]) == 2
    assert "--forgetting" in capsys.readouterr().err
    assert main(["identify", str(motor_npz), "--reference", "0", "1", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_estimation_figure_legends_use_the_estimator_names(motor_npz: Path) -> None:
    from teleop_mj.estimation import estimators as estimation
    from teleop_mj.cli.commands.estimate import compute_estimates

    data = np.load(motor_npz)
    t, y = data["t"], data["position"]
    est = compute_estimates(y, estimation.ConstantAccelerationModel(dt=2e-3), cutoff_hz=5.0)
    fig = estimation_plots.estimation_figure(t, est, ("kp", "kp_ss", "euler_lpf"), velocity=data["velocity"])
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert labels == ["kp", "kp_ss", "euler_lpf", "truth"]
    assert fig.axes[0].get_ylabel() == "velocity [rad/s]" and fig.axes[2].get_ylabel() == "acceleration [rad/s²]"
    assert len(fig.axes) == 4  # whole log and the zoom on its start
    import matplotlib.pyplot as plt

    plt.close(fig)
    fig = estimation_plots.estimation_figure(t, est, ("kf", "rts"), unit="m", zoom_s=0)
    assert len(fig.axes) == 2 and fig.axes[0].get_ylabel() == "velocity [m/s]"
    plt.close(fig)


def test_motor_source_falls_back_to_simulated_data(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(gallery, "DEFAULT_MOTOR_LOG", tmp_path / "absent" / "master_slave_500Hz.txt")
    src = gallery.motor_source(None, tmp_path)
    assert src.simulated and src.position == "position" and src.path.is_file()
    data = np.load(src.path)
    assert {"t", "position", "velocity", "acceleration", "voltage"} <= set(data.files)
    assert data["t"].size == 10_000 and data["t"][1] == pytest.approx(2e-3)
    assert gallery.motor_source("none", tmp_path) is None
    from teleop_mj.errors import InputError

    with pytest.raises(InputError, match="no such file"):
        gallery.motor_source(tmp_path / "missing.txt", tmp_path)


@pytest.mark.skipif(not gallery.DEFAULT_MOTOR_LOG.is_file(),
                    reason=f"shared motor log {gallery.DEFAULT_MOTOR_LOG} not present (CI keeps shared/ beside the clone)")
def test_the_default_source_is_the_shared_500hz_master_motor(tmp_path: Path) -> None:
    src = gallery.motor_source(None, tmp_path)
    assert not src.simulated and src.path == gallery.DEFAULT_MOTOR_LOG and src.position == "M_POS"
    assert gallery.DEFAULT_MOTOR_LOG.parent == gallery.ROOT.parent / "shared" / "data" / "motor_logs"
    assert "master motor" in src.label
