"""Installs that work anywhere: shipped data found through importlib.resources, configs by name, a wheel
installed into a fresh virtual environment and run from another folder, ``--version``, ``python -m
teleop_mj``, the license, the numpy bound, and a ``--help`` that imports no command."""
from __future__ import annotations

import importlib
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

import teleop_mj
from teleop_mj.config import shipped
from teleop_mj.cli import COMMANDS, HELP, build_parser, main, summary_parser
from teleop_mj.errors import ConfigError
from conftest import CONFIGS, ROOT

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
FIG3 = "fig03_four_channel_contact_sine"
#: What importing a command costs and ``--help`` must not pay.
HEAVY = ("numpy", "scipy", "mujoco", "rerun", "matplotlib", "pydantic", "yaml")


# ---------------------------------------------------------------------------------------------------
# The shipped data and configs by name


def test_a_checkout_finds_its_own_models_and_configs():
    assert shipped.models_dir() == ROOT / "models"
    assert shipped.configs_dir() == CONFIGS
    assert shipped.shipped_configs() == sorted(CONFIGS.glob("*.yaml"))
    from teleop_mj.motor import dc_motor
    from teleop_mj.core import plant

    assert plant.SCENE == ROOT / "models" / "teleop" / "scene.xml" and plant.SCENE.is_file()
    assert dc_motor.MODEL_PATH == ROOT / "models" / "dc_motor" / "dc_motor.xml" and dc_motor.MODEL_PATH.is_file()


@pytest.mark.parametrize("spelling", [FIG3, f"{FIG3}.yaml", f"configs/{FIG3}.yaml"])
def test_a_shipped_config_is_found_by_name_from_any_folder(spelling, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no configs/ here
    assert shipped.resolve_config(spelling) == CONFIGS / f"{FIG3}.yaml"
    exp = teleop_mj.load(spelling)
    assert exp.name == FIG3 and exp.model_dump() == teleop_mj.load(CONFIGS / f"{FIG3}.yaml").model_dump()


def test_a_file_here_wins_over_the_shipped_config_of_that_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    local = tmp_path / f"{FIG3}.yaml"
    local.write_text(f"extends: {CONFIGS / 'base' / 'seed.yaml'}\narchitecture: {{type: pp}}\n")
    assert shipped.resolve_config(f"{FIG3}.yaml") == Path(f"{FIG3}.yaml")
    assert teleop_mj.load(f"{FIG3}.yaml").architecture.type == "pp"
    assert teleop_mj.load(FIG3).architecture.type == "four_channel"  # no file called that: the shipped one


@pytest.mark.parametrize("bad", ["fig03_four_channel_contact_sin", "base/seed", "../configs/" + FIG3,
                                 "nowhere/" + FIG3 + ".yaml", "", "."])
def test_neither_a_file_nor_a_shipped_name_is_a_config_error(bad, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert shipped.find_config(bad) is None
    with pytest.raises(ConfigError, match="no such config file"):
        shipped.resolve_config(bad)


def test_a_near_miss_names_the_closest_shipped_configs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "fig03_four_channel_contact_sin", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"close to it: {FIG3}" in err
    assert not (tmp_path / "o").exists()


def test_run_by_name_from_another_folder_matches_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["--set", "sim.duration=0.5", "--no-rrd", "--quiet"]
    assert main(["run", FIG3, *args, "--out", "by_name"]) == 0
    assert main(["run", str(CONFIGS / f"{FIG3}.yaml"), *args, "--out", "by_path"]) == 0
    a, b = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("by_name", "by_path"))
    for m in (a, b):
        m.pop("us_per_step")
    assert a == b and a["steps"] == 500


def test_regress_fails_when_it_finds_no_configs(tmp_path, monkeypatch, capsys):
    empty = tmp_path / "configs"
    empty.mkdir()
    monkeypatch.setattr(shipped, "configs_dir", lambda: empty)
    assert shipped.shipped_configs() == []
    assert main(["regress"]) == 1
    assert "no configs to check" in capsys.readouterr().err


def test_regress_checks_a_named_config_and_refuses_a_missing_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["regress", "hybrid_pp"]) == 0
    assert capsys.readouterr().out.strip() == "hybrid_pp: ok"
    assert main(["regress", "hybrid_pp", "--file", str(tmp_path / "none.json")]) == 2
    assert "no such regression file" in capsys.readouterr().err
    assert main(["regress", "no_such_config"]) == 2  # found before any run
    # The guard still bites from a named config: a stored value 1 % off fails.
    stored = json.loads((ROOT / "tests" / "regression.json").read_text())["hybrid_pp"]
    (tmp_path / "off.json").write_text(json.dumps({"hybrid_pp": dict(stored, position_rmse=stored["position_rmse"] * 1.01)}))
    assert main(["regress", "hybrid_pp", "--file", str(tmp_path / "off.json")]) == 1
    assert "position_rmse" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------------
# The command line: --version, python -m teleop_mj, a --help that imports nothing heavy


def test_version_is_one_number_everywhere(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"teleop-mj {teleop_mj.__version__}"
    assert re.fullmatch(r"\d+\.\d+\.\d+", teleop_mj.__version__)
    assert PYPROJECT["project"]["dynamic"] == ["version"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "teleop_mj.__version__"}


def test_the_summary_help_lists_what_each_command_registers():
    def helps(parser):
        sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        return [(a.dest, a.help) for a in sub._choices_actions]

    assert set(HELP) == set(COMMANDS), "teleop_mj.cli.HELP needs one line per command in COMMANDS"
    assert helps(summary_parser()) == helps(build_parser()), "teleop_mj.cli.HELP differs from a command's help"


def _fresh(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env,
                          cwd=ROOT)


def test_help_and_version_import_no_command_and_no_heavy_module():
    code = ("import sys\nfrom teleop_mj.cli import main\n"
            "for argv in (['--help'], ['--version']):\n"
            "    try:\n        main(argv)\n    except SystemExit as e:\n        assert e.code == 0, e.code\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r} or m.startswith('teleop_mj.')))")
    proc = _fresh(code)
    assert proc.returncode == 0, proc.stderr
    loaded = eval(proc.stdout.strip().splitlines()[-1])  # noqa: S307 - our own printed list
    assert loaded == ["teleop_mj.cli", "teleop_mj.errors"]


def test_help_takes_under_half_a_second():
    """Best of three fresh interpreters (start-up included), measured with ``python -m teleop_mj``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "teleop_mj", "--help"], capture_output=True, text=True,
                              timeout=60, env=env, cwd=ROOT)
        best = min(best, time.perf_counter() - t0)
        assert proc.returncode == 0 and "bench-sweep" in proc.stdout
    assert best < 0.5, f"teleop-mj --help took {best:.2f} s"


def test_a_command_still_gets_its_full_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--help"])
    assert exc.value.code == 0 and "--connect" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["nope"])
    assert exc.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err


def test_the_package_names_resolve_lazily():
    for name in teleop_mj.__all__:
        assert getattr(teleop_mj, name) is not None
    assert teleop_mj.simulate is importlib.import_module("teleop_mj.core.loop").simulate
    assert teleop_mj.config is importlib.import_module("teleop_mj.config")  # submodules as attributes
    with pytest.raises(AttributeError):
        teleop_mj.no_such_name  # noqa: B018


# ---------------------------------------------------------------------------------------------------
# Metadata: license, numpy bound


def test_the_license_is_an_spdx_expression_with_its_file():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text


def _lower_bound(requirements: list[str], name: str) -> str:
    for req in requirements:
        m = re.fullmatch(rf"{name}\s*>=\s*([\w.]+)(?:\s*[,;].*)?", req.split("#")[0].strip())
        if m and ";" not in req.split(m.group(1), 1)[1]:  # not an extra's requirement
            return m.group(1)
    raise AssertionError(f"no {name}>= bound in {requirements}")


def test_the_numpy_bound_is_rerun_sdks():
    ours = _lower_bound(PYPROJECT["project"]["dependencies"], "numpy")
    rerun_req = [r for r in metadata.requires("rerun-sdk") or [] if "extra ==" not in r]
    assert ours == _lower_bound(rerun_req, "numpy")
    assert metadata.version("rerun-sdk").startswith("0.41.")


# ---------------------------------------------------------------------------------------------------
# A wheel, installed non-editable into a fresh virtual environment, run from another folder

#: What the build needs from the checkout (and nothing else: the wheel test builds from a copy of these).
BUILD_INPUTS = ("pyproject.toml", "setup.py", "README.md", "LICENSE", "teleop_mj", "models", "configs")


def _checkout_files(folder: str) -> set[str]:
    base = ROOT / folder
    return {p.relative_to(ROOT).as_posix() for p in base.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and not p.name.endswith(".pyc")}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built by pip from a copy of the build inputs (the checkout stays clean)."""
    src = tmp_path_factory.mktemp("src")
    for name in BUILD_INPUTS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(ROOT / name, src / name)
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)]
    try:
        import setuptools

        if int(setuptools.__version__.split(".")[0]) >= 77:  # offline: this environment's setuptools
            cmd.insert(4, "--no-build-isolation")
    except ImportError:
        pass
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (whl,) = out.glob("teleop_mj-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed (not editable); the dependencies come from this
    environment's site-packages through a .pth line (no network, no copy)."""
    env_dir = tmp_path_factory.mktemp("venv") / "fresh"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True, timeout=120)
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(env_dir / "bin" / "python"), "install",
                           "-q", "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    site = subprocess.run([str(env_dir / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # every site-packages this interpreter sees (its own, and any it reaches through .pth lines itself)
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"],
            *(p for p in sys.path if Path(p).name in ("site-packages", "dist-packages"))}
    (Path(site) / "_teleop_mj_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    return env_dir


def _in(venv: Path, cwd: Path, *argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return subprocess.run([str(venv / "bin" / argv[0]), *argv[1:]], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=timeout)


@pytest.mark.slow
def test_the_wheel_holds_the_code_models_and_configs(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("teleop_mj", "models", "configs"):
        inside = {f if folder == "teleop_mj" else f"teleop_mj/{f}" for f in _checkout_files(folder)}
        missing = sorted(inside - names)
        assert not missing, f"not in the wheel (package-data globs in pyproject.toml?): {missing[:5]}"
    meta = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("dist-info/METADATA"))).decode()
    assert "License-Expression: MIT" in meta and f"Version: {teleop_mj.__version__}" in meta
    assert any(n.endswith("dist-info/licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "docs/")) for n in names)


@pytest.mark.slow
def test_the_installed_wheel_runs_from_another_folder(venv, tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _in(venv, work, "python", "-c", "import teleop_mj, teleop_mj.config.shipped as r; "
                "print(teleop_mj.__file__); print(r.models_dir()); print(r.configs_dir())")
    assert where.returncode == 0, where.stderr
    site = str(venv)
    assert all(line.startswith(site) for line in where.stdout.split()), where.stdout  # not the checkout

    for argv in (("teleop-mj", "--version"), ("python", "-m", "teleop_mj", "--version")):
        proc = _in(venv, work, *argv)
        assert proc.returncode == 0 and proc.stdout.strip() == f"teleop-mj {teleop_mj.__version__}", proc.stderr

    # run NAME: the four contract files, and the physics of the checkout's run, to the last bit
    proc = _in(venv, work, "teleop-mj", "run", FIG3, "--set", "sim.duration=1", "--out", "out", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (work / "out").iterdir()) == ["config.yaml", "metrics.json", "recording.rrd",
                                                                "trace.npz"]
    import numpy as np

    from teleop_mj.core.loop import simulate

    here = simulate(teleop_mj.load(CONFIGS / f"{FIG3}.yaml", ["sim.duration=1"]))
    trace = np.load(work / "out" / "trace.npz")
    for sig in ("x_m", "x_s", "f_h", "f_e"):
        np.testing.assert_array_equal(trace[sig], here.signals[sig])

    # regress: a named config against the checkout's file passes; without a file it says why (exit 2)
    proc = _in(venv, work, "teleop-mj", "regress", "hybrid_pp", "--file", str(ROOT / "tests" / "regression.json"))
    assert proc.returncode == 0 and proc.stdout.strip() == "hybrid_pp: ok", proc.stdout + proc.stderr
    proc = _in(venv, work, "teleop-mj", "regress", "hybrid_pp")
    assert proc.returncode == 2 and "pass --file" in proc.stderr and proc.stderr.count("\n") == 1

    # bench and gallery find their shipped configs
    proc = _in(venv, work, "teleop-mj", "bench", "--quick", "--duration", "0.05", "--only", "pp")
    assert proc.returncode == 0 and re.search(r"^pp\s+\d", proc.stdout, re.M), proc.stdout + proc.stderr
    proc = _in(venv, work, "teleop-mj", "gallery", "--only", "fig03_four_channel_contact_sine_d0", "--set",
               "sim.duration=0.5", "--motor-log", "none", "--out", "gallery", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (work / "gallery" / "fig03_four_channel_contact_sine_d0.png").stat().st_size > 10_000
    index = (work / "gallery" / "README.md").read_text()
    assert "teleop-mj run configs/fig03_four_channel_contact_sine_d0.yaml --plot" in index
    assert sorted(p.name for p in work.iterdir()) == ["gallery", "out"]  # nothing else written here
