"""``teleop-mj gallery``: every shipped figNN config rendered and indexed; new configs picked up by name."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

from teleop_mj.apps import gallery  # noqa: E402
from teleop_mj.cli import main  # noqa: E402
from conftest import CONFIGS, ROOT  # noqa: E402
from test_plotting import assert_picture  # noqa: E402

pytestmark = pytest.mark.slow  # renders every seed figure: ~30 s; run with --full (CI does)

SHIPPED = sorted(p for p in CONFIGS.glob("fig*.yaml") if gallery.figure_number(p) is not None)
DOCS = ROOT / "docs" / "gallery"
MOTOR_STEMS = {num: stem for num, (_, stem) in gallery.MOTOR_FIGURES.items()}


def test_figure_numbers_come_from_the_file_name():
    assert gallery.figure_number("configs/fig03_four_channel_contact_sine.yaml") == 3
    assert gallery.figure_number("fig23_scattering_pf_delay400.yml") == 23
    assert gallery.figure_number("pf_contact_sine.yaml") is None
    assert gallery.figure_number("fig3.yaml") is None and gallery.figure_number("figure03_x.yaml") is None
    assert set(gallery.SEED_FIGURES) >= set(range(2, 36))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    """The gallery of every shipped config, shortened to 4 s a run (the pictures are the real pipeline), and
    figures 7-13 from simulated DC-motor data (never the shared logs)."""
    out = tmp_path_factory.mktemp("gallery")
    assert main(["gallery", "--out", str(out), "--set", "sim.duration=4", "--motor-log", "sim", "--quiet"]) == 0
    return out


def test_every_shipped_seed_config_gets_a_picture(rendered: Path):
    assert SHIPPED, "no configs/figNN_*.yaml shipped"
    for cfg in SHIPPED:
        assert_picture(rendered / f"{cfg.stem}.png")
    for num, paths in gallery.discover(CONFIGS).items():
        if len(paths) > 1:
            assert_picture(rendered / f"fig{num:02d}_compare.png")


def test_the_index_maps_each_seed_figure_to_its_configs_command_and_picture(rendered: Path):
    index = (rendered / "README.md").read_text()
    for num in range(2, 36):
        assert f"\n| {num} | {gallery.SEED_FIGURES[num]} |" in index, num
    for cfg in SHIPPED:
        assert f"[`{cfg.name}`](" in index
        assert f"({cfg.stem}.png)" in index and f"![{cfg.stem}]({cfg.stem}.png)" in index
        assert f"teleop-mj run configs/{cfg.name} --plot" in index
    assert "| 3 | " + gallery.SEED_FIGURES[3] + " | [`fig03_four_channel_contact_sine.yaml`]" in index
    store = json.loads((rendered / "gallery.json").read_text())
    assert set(store) == {c.stem for c in SHIPPED} | set(MOTOR_STEMS.values())
    assert store["fig03_four_channel_contact_sine"]["metrics"]["stable"] is True
    assert "us_per_step" not in store["fig03_four_channel_contact_sine"]["metrics"]  # reproducible index


def _motor_rows(index: str) -> dict[int, str]:
    rows = {}
    for line in index.splitlines():
        for num in MOTOR_STEMS:
            if line.startswith(f"| {num} | {gallery.SEED_FIGURES[num]} |"):
                rows[num] = line
    return rows


def test_seed_figures_7_to_13_are_drawn_from_the_motor_log_with_their_command(rendered: Path):
    index = (rendered / "README.md").read_text()
    rows = _motor_rows(index)
    assert sorted(rows) == list(range(7, 14))
    for num, stem in MOTOR_STEMS.items():
        assert_picture(rendered / f"{stem}.png")
        command = "estimate" if num <= 9 else "identify"
        assert f"`teleop-mj {command} dc_motor_sim.npz " in rows[num] and "--plot`" in rows[num], rows[num]
        assert rows[num].endswith(f"| [{stem}.png]({stem}.png) |"), rows[num]
        assert f"![{stem}]({stem}.png)" in index
    assert "--gain 0.54" in rows[12] and "no config yet" not in "".join(rows.values())
    store = json.loads((rendered / "gallery.json").read_text())
    assert store["fig12_adaptive"]["metrics"]["adaptive_gain"] == 0.54
    assert isinstance(store["fig12_adaptive"]["metrics"]["diverged"], bool)
    assert "simulated MuJoCo DC motor" in store["fig07_kalman_filter"]["source"]


def test_only_re_renders_a_motor_figure_and_keeps_the_index_complete(rendered: Path, tmp_path: Path):
    out = tmp_path / "g"
    shutil.copytree(rendered, out)
    (out / "fig07_kalman_filter.png").unlink()
    before = (out / "fig11_rls.png").stat().st_mtime_ns
    assert main(["gallery", "--out", str(out), "--only", "fig12_*", "--motor-log", "sim", "--quiet"]) == 0
    assert_picture(out / "fig12_adaptive.png")
    assert (out / "fig11_rls.png").stat().st_mtime_ns == before  # not selected, not redrawn
    rows = _motor_rows((out / "README.md").read_text())
    assert rows[7].endswith("| not rendered |") and "`teleop-mj estimate dc_motor_sim.npz" in rows[7]
    assert rows[11].endswith("| [fig11_rls.png](fig11_rls.png) |")


def test_a_missing_motor_log_is_an_input_error(tmp_path: Path, capsys):
    assert main(["gallery", "--out", str(tmp_path / "g"), "--only", "fig07_*",
                 "--motor-log", str(tmp_path / "nope.txt")]) == 2
    assert "nope.txt: no such file" in capsys.readouterr().err


def _configs_with(tmp_path: Path, extra: dict[str, str]) -> Path:
    """A configs directory with the shipped base plus the given files."""
    configs = tmp_path / "configs"
    shutil.copytree(CONFIGS / "base", configs / "base")
    for name, text in extra.items():
        (configs / name).write_text(text)
    return configs


def test_new_figure_configs_are_picked_up_by_their_prefix_and_grouped(tmp_path: Path):
    configs = _configs_with(tmp_path, {
        "fig23_pf_delay40.yaml": "extends: base/seed.yaml\narchitecture: {type: pf}\nchannel: {delay: 40}\n"
                                 "sim: {duration: 1.0}\n",
        "fig23_pp_delay40.yaml": "extends: base/seed.yaml\narchitecture: {type: pp}\nchannel: {delay: 40}\n"
                                 "sim: {duration: 1.0}\n",
        "fig15_pf_contact.yaml": "description: stand-in\nextends: base/seed.yaml\narchitecture: {type: pf}\n"
                                 "sim: {duration: 1.0}\n",
        "pf_not_a_figure.yaml": "extends: base/seed.yaml\narchitecture: {type: pf}\n",
    })
    out = tmp_path / "g"
    assert main(["gallery", "--configs", str(configs), "--out", str(out), "--motor-log", "none", "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == [
        "fig15_pf_contact.png", "fig23_compare.png", "fig23_pf_delay40.png", "fig23_pp_delay40.png"]
    index = (out / "README.md").read_text()
    assert "| 15 | " + gallery.SEED_FIGURES[15] + " | [`fig15_pf_contact.yaml`]" in index
    assert "![figure 23, compared](fig23_compare.png)" in index and "pf_not_a_figure" not in index
    assert "| 3 | " + gallery.SEED_FIGURES[3] + " | — (no config yet) | |" in index

    # A partial re-render keeps the index complete and the other pictures in place.
    (out / "fig23_pp_delay40.png").unlink()
    assert main(["gallery", "--configs", str(configs), "--out", str(out), "--only", "fig15", "--motor-log", "none",
                 "--quiet"]) == 0
    index = (out / "README.md").read_text()
    assert "![fig23_pf_delay40](fig23_pf_delay40.png)" in index and "| not rendered |" in index
    assert "Metrics: `contact_force_rmse`" in index.split("### `fig23_pf_delay40`")[1]


def test_a_bad_config_is_reported_and_the_others_still_render(tmp_path: Path, capsys):
    configs = _configs_with(tmp_path, {
        "fig02_ok.yaml": "extends: base/seed.yaml\narchitecture: {type: pp}\nsim: {duration: 0.5}\n",
        "fig03_bad.yaml": "extends: base/seed.yaml\narchitecture: {type: pp}\nmaster: {mass: -1}\n",
    })
    out = tmp_path / "g"
    assert main(["gallery", "--configs", str(configs), "--out", str(out), "--motor-log", "none", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "fig03_bad.yaml: master.mass" in err and "Traceback" not in err
    assert (out / "fig02_ok.png").is_file() and not (out / "fig03_bad.png").exists()
    assert "**Failed:** master.mass" in (out / "README.md").read_text()


def test_no_matching_configs_exits_2(tmp_path: Path, capsys):
    assert main(["gallery", "--out", str(tmp_path / "g"), "--only", "fig99_nothing"]) == 2
    assert "no figNN_*.yaml configs matching fig99_nothing" in capsys.readouterr().err


def test_the_committed_gallery_covers_every_shipped_config():
    """docs/gallery is rendered from the shipped configs; re-run ``teleop-mj gallery`` when one is added."""
    index = (DOCS / "README.md").read_text()
    missing = [c.name for c in SHIPPED if not (DOCS / f"{c.stem}.png").is_file() or f"({c.stem}.png)" not in index]
    assert not missing, f"docs/gallery lacks {missing}: run `teleop-mj gallery`"
    rows = _motor_rows(index)
    for num, stem in MOTOR_STEMS.items():  # seed figures 7-13: command and an existing picture
        assert num in rows and "`teleop-mj " in rows[num], f"docs/gallery: figure {num} has no command"
        assert rows[num].endswith(f"| [{stem}.png]({stem}.png) |") and (DOCS / f"{stem}.png").is_file(), rows[num]
    total = 0
    for png in DOCS.glob("*.png"):
        assert png.stat().st_size < 200_000, png
        total += png.stat().st_size
    assert total < 150_000 * max(len(SHIPPED), 1)


def test_identification_figures_use_the_seed_preset(tmp_path: Path):
    """Figures 10-13 reproduce the seed's, so they keep its pre-processing (``--preset seed``); the default
    consistent preset is what docs/motor_identification.md recommends."""
    out = tmp_path / "g"
    assert main(["gallery", "--out", str(out), "--only", "fig10_*", "--motor-log", "sim", "--quiet"]) == 0
    rows = _motor_rows((out / "README.md").read_text())
    assert "`teleop-mj identify dc_motor_sim.npz --position position --preset seed " in rows[10], rows[10]
    metrics = json.loads((out / "gallery.json").read_text())["fig10_ls_fit"]["metrics"]
    assert metrics["preset"] == "seed"
    # the seed's tuning on a motor with the seed's k: biased by > 20 % and flagged (R^2 < 0.9)
    assert abs(metrics["ls_k"] / gallery.SEED_K - 1) > 0.2 and metrics["ls_valid"] is False
