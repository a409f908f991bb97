"""``teleop-mj plot``: figures from a run directory, panels chosen by signal names, exit 2 on bad input."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from teleop_mj.output import plotting  # noqa: E402
from teleop_mj.cli import main  # noqa: E402
from conftest import CONFIGS  # noqa: E402

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
FIG2 = CONFIGS / "fig02_four_channel_free_sine.yaml"


def assert_picture(path: Path, *, max_bytes: int = 200_000) -> None:
    """A real picture: a PNG, not too big, not blank (pixel variance, and some ink on the page)."""
    import matplotlib.image as mpimg

    assert path.is_file(), path
    assert 5_000 < path.stat().st_size < max_bytes, (path, path.stat().st_size)
    img = mpimg.imread(path)[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert img.std() > 0.05, f"{path.name}: nearly uniform (std {img.std():.3f})"
    ink = (img.mean(axis=2) < 0.8).mean()
    assert 0.01 < ink < 0.6, f"{path.name}: {ink:.3f} of the pixels are dark"


@pytest.fixture(scope="module")
def fig3_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "fig3"
    assert main(["run", str(FIG3), "--set", "sim.duration=4", "--out", str(out), "--no-rrd", "--quiet"]) == 0
    return out


def test_plot_writes_the_seed_layout_for_a_contact_run(fig3_run: Path, tmp_path: Path, capsys):
    out = tmp_path / "png"
    assert main(["plot", str(fig3_run), "--out", str(out)]) == 0
    assert "figure.png" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "force.png", "position.png", "velocity.png"]
    for png in out.iterdir():
        assert_picture(png)


def test_the_figure_has_the_reference_the_wall_and_the_signal_names(fig3_run: Path):
    signals, info = plotting.load_run(fig3_run)
    assert info.wall == 0.8 and info.architecture == "four_channel" and info.metrics["stable"] is True
    fig = plotting.figure(signals, info)
    try:
        axes = fig.axes
        assert [ax.get_ylabel() for ax in axes] == ["position [m]", "velocity [m/s]", "force [N]"]
        labels = [[line.get_label() for line in ax.get_lines()] for ax in axes]
        assert labels == [["x_ref", "x_m", "x_s", "wall (0.8 m)"], ["v_m", "v_s"], ["f_h", "f_e"]]
        wall = axes[0].get_lines()[3]
        np.testing.assert_array_equal(wall.get_ydata(), [0.8, 0.8])
        np.testing.assert_array_equal(axes[2].get_lines()[1].get_ydata(), signals["f_e"])
        assert axes[-1].get_xlabel() == "time t [s]"
        assert "DIVERGED" not in fig.texts[0].get_text() and "fig03" in fig.texts[0].get_text()
    finally:
        plotting._pyplot().close(fig)


def test_free_motion_has_no_wall_line(tmp_path: Path):
    out = tmp_path / "fig2"
    assert main(["run", str(FIG2), "--set", "sim.duration=1", "--out", str(out), "--no-rrd", "--plot",
                 "--quiet"]) == 0
    assert_picture(out / "figure.png")
    signals, info = plotting.load_run(out)
    assert info.wall is None
    fig = plotting.figure(signals, info)
    try:
        assert [line.get_label() for line in fig.axes[0].get_lines()] == ["x_ref", "x_m", "x_s"]
    finally:
        plotting._pyplot().close(fig)


def _synthetic(n: int = 500) -> dict[str, np.ndarray]:
    t = np.arange(n) * 1e-3
    base = {name: np.sin(t * (i + 1)) for i, name in enumerate(
        ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s"))}
    extra = {name: np.cos(t * (i + 2)) for i, name in enumerate(
        ("wave_u_m", "wave_v_m", "wave_u_s", "wave_v_s", "E_channel", "H_m", "H_s", "tau_m_tl", "tau_s_tl"))}
    return {"t": t, **base, **extra, "not_a_series": np.zeros(3), "a_m_est": t}


def test_panels_follow_the_signal_families_present():
    panels = plotting.panels_for(_synthetic())
    names = {pid: [s for s, _ in lines] for pid, lines in panels.items()}
    assert list(names) == ["position", "velocity", "force", "waves", "energy", "transparency"]
    assert names["position"] == ["x_m", "x_s"]  # no x_ref in this trace: no reference line
    assert names["waves"] == ["wave_u_m", "wave_v_m", "wave_u_s", "wave_v_s"]
    assert names["energy"] == ["E_channel", "H_m", "H_s"]
    assert names["transparency"] == ["tau_m_tl", "tau_m", "tau_s_tl", "tau_s"]
    plain = {k: v for k, v in _synthetic().items() if not k.startswith(("wave_", "E_", "H_")) and "_tl" not in k}
    assert list(plotting.panels_for(plain)) == ["position", "velocity", "force"]


def test_scattering_and_two_layer_traces_get_their_panels_drawn(tmp_path: Path):
    run = tmp_path / "run"
    run.mkdir()
    np.savez(run / "trace.npz", **_synthetic())
    (run / "metrics.json").write_text(json.dumps({"stable": False, "contact_force_rmse": 1.5}))
    (run / "config.yaml").write_text("name: syn\nenvironment: {type: wall, position: 0.5}\n"
                                     "architecture: {type: two_layer_pf}\nchannel: {delay: 10}\n")
    paths = plotting.plot_run(run)
    assert [p.name for p in paths] == ["figure.png", "position.png", "velocity.png", "force.png", "waves.png",
                                       "energy.png", "transparency.png"]
    for p in paths:
        assert_picture(p, max_bytes=250_000)
    signals, info = plotting.load_run(run)
    assert info.wall == 0.5 and info.delay == 10
    fig = plotting.figure(signals, info)
    try:
        assert len(fig.axes) == 6 and "DIVERGED" in fig.texts[0].get_text()
    finally:
        plotting._pyplot().close(fig)


@pytest.mark.parametrize("make", ["missing_dir", "empty_dir", "corrupt_trace", "no_time"])
def test_plot_exits_2_with_one_line_on_a_bad_run_dir(tmp_path: Path, capsys, make):
    run = tmp_path / "run"
    if make != "missing_dir":
        run.mkdir()
    if make == "corrupt_trace":
        (run / "trace.npz").write_bytes(b"not a zip")
    if make == "no_time":
        np.savez(run / "trace.npz", x_m=np.zeros(10))
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("teleop-mj: error: ") and "Traceback" not in err[0]
    assert ("trace" in err[0]) or ("no such run directory" in err[0])
    assert not run.exists() or not any(p.suffix == ".png" for p in run.iterdir())


def test_an_mjcf_run_gets_one_figure_per_task_axis_with_that_axis_columns(tmp_path: Path):
    """A d = 3 run (the cartesian fixtures, three PID axes): figure_q0..q2, each drawing column i of every
    (T, d) signal, the axis's own metric in its subtitle, and its task actuator force as tau_m."""
    import yaml

    models = Path(__file__).parent / "models"
    cfg = tmp_path / "cart.yaml"
    refs = [{"type": "sine", "amplitude": a, "frequency": 1.0} for a in (0.1, -0.2, 0.3)]
    cfg.write_text(yaml.safe_dump(dict(
        architecture={"type": "pp"}, sim={"duration": 0.5}, environment={"type": "none"},
        master={"model": str(models / "cartesian3_master.xml"), "task": "joints"},
        slave={"model": str(models / "cartesian3_slave.xml"), "task": "joints"},
        operator={"type": "pid", "kp": 300.0, "ki": 0.0, "kd": 30.0, "reference": refs})))
    run = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(run), "--no-rrd", "--quiet"]) == 0
    paths = plotting.plot_run(run, tmp_path / "png")
    assert [p.name for p in paths] == ["figure.png", "figure_q0.png", "figure_q1.png", "figure_q2.png"]
    for png in paths:
        assert_picture(png)
    signals, info = plotting.load_run(run)
    for i in range(3):
        axis = plotting.axis_signals(signals, i, 3)
        np.testing.assert_array_equal(axis["x_s"], signals["x_s"][:, i])
        np.testing.assert_array_equal(axis["tau_s"], signals["tau_s_task"][:, i])
        assert "q_m" not in axis and np.ndim(axis["f_h"]) == 1
        lines = {ln.get_label(): ln.get_ydata() for ax in plotting.figure(axis, info).axes for ln in ax.get_lines()}
        np.testing.assert_array_equal(lines["x_m"], signals["x_m"][:, i])
    metrics = json.loads((run / "metrics.json").read_text())
    per_axis = plotting._axis_metrics(metrics, "q2")
    assert per_axis["position_rmse"] == metrics["position_rmse_q2"] != metrics["position_rmse"]


@pytest.mark.parametrize("env,expected", [
    ({"type": "plane", "position": [0.3, 0.0, 0.5], "normal": [0.0, 0.0, 1.0]},
     "plane at [0.3, 0, 0.5] m, normal [0, 0, 1]"),
    ({"type": "box", "position": [0.4, 0.0, 0.45], "size": [0.05, 0.05, 0.05]}, "box at [0.4, 0, 0.45] m"),
    ({"type": "none"}, "free motion"),
    ({"type": "wall", "position": 0.02}, "wall at 0.02 m"),
])
def test_the_title_names_the_environment(env, expected):
    """A run onto a plane or a box is not titled "free motion" (the wall and free-motion titles unchanged)."""
    from teleop_mj.output.plotting import RunInfo, _title

    title = _title(RunInfo.from_config({"name": "r", "environment": env}))
    assert title.split(" | ")[-1] == expected, title
