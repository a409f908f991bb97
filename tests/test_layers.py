"""Layers (issue 14, first piece): library modules never reach up into the CLI.

* No module of ``teleop_mj/`` other than ``cli.py``, ``__main__.py`` and ``commands/*`` imports
  ``teleop_mj.cli`` or ``teleop_mj.commands`` (imports parsed with :mod:`ast`, those inside functions too),
  and ``build_parser`` is called nowhere but in ``cli.py``.
* What the commands did themselves is in the library and gives the same outputs: the run directory
  (:mod:`teleop_mj.run_dir`), the motor jobs of the gallery (:mod:`teleop_mj.motor_estimate`,
  :mod:`teleop_mj.motor_identify`), the hybrid analysis's config checks (:func:`teleop_mj.analysis.check_experiment`).
"""
from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import analysis, config
from teleop_mj import dc_motor as dm
from teleop_mj.cli import build_parser, main
from teleop_mj.errors import ConfigError
from conftest import CONFIGS, ROOT

PACKAGE = ROOT / "teleop_mj"
UPPER = ("teleop_mj.cli", "teleop_mj.commands")


def _upper_imports(source: str, module: str) -> list[str]:
    """The modules of :data:`UPPER` that ``source`` (module ``module``, dotted) imports, anywhere in it:
    ``import``, ``from ... import`` (relative too, and ``from teleop_mj import cli``) and string literals given
    to ``importlib.import_module`` / ``__import__``."""
    package = module.rsplit(".", 1)[0]
    found = []

    def upper(name: str) -> bool:
        return any(name == u or name.startswith(u + ".") for u in UPPER)

    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if fname in ("import_module", "__import__"):
                names = [a.value for a in node.args[:1] if isinstance(a, ast.Constant) and isinstance(a.value, str)]
        found += [n for n in names if upper(n)]
    return found


def _build_parser_calls(source: str) -> int:
    n = 0
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            func = node.func
            if (isinstance(func, ast.Name) and func.id == "build_parser") or (
                    isinstance(func, ast.Attribute) and func.attr == "build_parser"):
                n += 1
    return n


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        yield path, ".".join(rel.parts).removesuffix(".__init__")


def test_the_checks_see_every_form_of_import_and_call():
    """The scanner itself: each form is caught (a scanner that finds nothing would pass anything)."""
    mod = "teleop_mj.gallery"
    assert _upper_imports("import teleop_mj.cli", mod) == ["teleop_mj.cli"]
    assert _upper_imports("def f():\n    from teleop_mj import cli\n", mod) == ["teleop_mj.cli"]
    assert _upper_imports("def f():\n    from teleop_mj.commands.run import write_outputs\n", mod)
    assert _upper_imports("from .commands import estimate", mod)
    assert _upper_imports("from ..commands import estimate", "teleop_mj.sweep.runner")
    assert _upper_imports("import importlib\nimportlib.import_module('teleop_mj.commands.run')", mod)
    assert not _upper_imports("from teleop_mj import config, plotting\nimport teleop_mj.cli_helpers", mod)
    assert not _upper_imports("from . import run_dir", mod)
    assert _build_parser_calls("from teleop_mj import cli\ndef f():\n    cli.build_parser().parse_args([])") == 1
    assert _build_parser_calls("build_parser('run')") == 1 and _build_parser_calls("x = build_parser") == 0


def test_library_modules_never_import_the_cli_or_a_command():
    allowed = {"teleop_mj.cli", "teleop_mj.__main__"}
    seen, offenders = 0, {}
    for path, module in _modules():
        if module in allowed or module == "teleop_mj.commands" or module.startswith("teleop_mj.commands."):
            continue
        seen += 1
        found = _upper_imports(path.read_text(), module)
        if found:
            offenders[module] = found
    assert seen > 20, "the package was not found"
    assert not offenders, f"library modules importing the CLI layer: {offenders}"


def test_build_parser_is_called_only_in_cli():
    calls = {module: n for path, module in _modules() if module != "teleop_mj.cli"
             and (n := _build_parser_calls(path.read_text()))}
    assert not calls, f"build_parser called outside teleop_mj/cli.py: {calls}"
    assert _build_parser_calls((PACKAGE / "cli.py").read_text()) >= 1  # the scan does see cli.py's own calls


def test_run_writes_its_directory_through_the_library():
    from teleop_mj import run_dir
    from teleop_mj.commands import run

    assert run.write_outputs is run_dir.write_outputs and run.RUN_FILES == run_dir.RUN_FILES
    assert run_dir.RUN_FILES == ("recording.rrd", "trace.npz", "metrics.json", "config.yaml")


# --- the gallery's motor jobs: the same options as the command line it shows ---------------------------

@pytest.mark.parametrize("simulated", [True, False])
@pytest.mark.parametrize("command", ["estimate", "identify"])
def test_gallery_motor_options_equal_the_parsed_command_line(command: str, simulated: bool, tmp_path: Path):
    """The options the gallery passes to the library are those ``teleop-mj`` parses from the arguments the
    gallery's index shows (:func:`teleop_mj.gallery._motor_argv`), field by field."""
    from teleop_mj import gallery

    source = gallery.MotorSource(path=tmp_path / "log.npz", position="M_POS", simulated=simulated, label="x")
    out = tmp_path / f"motor_{command}"
    opts = gallery._motor_options(command, source, out)
    args = build_parser().parse_args(gallery._motor_argv(command, source, shown=False) + ["--out", str(out)])
    parsed = {f.name: getattr(args, f.name) for f in dataclasses.fields(opts)}
    mine = dataclasses.asdict(opts)
    if command == "identify":
        parsed["reference"] = tuple(parsed["reference"])  # argparse nargs=2 gives a list
        assert mine["preset"] == "seed" and mine["gain"] == gallery.SEED_ADAPTIVE_GAIN
        assert mine["reference_name"] == ("true" if simulated else "seed")
    assert mine == parsed


@pytest.fixture(scope="module")
def motor_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rng = np.random.default_rng(7)
    volts = dm.random_steps(1500, dt=2e-3, amplitude=2.0, hold_s=0.4, rng=rng)
    rec = dm.simulate_dc_motor(volts, dt=2e-3, noise_std=1e-4, rng=rng)
    path = tmp_path_factory.mktemp("layers") / "motor.npz"
    np.savez(path, **rec.as_arrays())
    return path


def _json_without_input(path: Path) -> dict:
    doc = json.loads(path.read_text())
    doc.pop("input")
    return doc


def test_library_motor_jobs_write_what_the_commands_write(motor_npz: Path, tmp_path: Path, capsys):
    """Two paths to the same files: ``teleop-mj estimate``/``identify`` and the library functions the
    gallery calls (same JSON, same CSV), the library printing nothing."""
    from teleop_mj import motor_estimate, motor_identify

    assert main(["estimate", str(motor_npz), "--out", str(tmp_path / "cli_est")]) == 0
    assert main(["identify", str(motor_npz), "--preset", "seed", "--gain", "0.54", "--out",
                 str(tmp_path / "cli_id")]) == 0
    capsys.readouterr()
    est = motor_estimate.estimate(motor_estimate.EstimateOptions(input=str(motor_npz), out=tmp_path / "lib_est"))
    ident = motor_identify.identify(motor_identify.IdentifyOptions(input=str(motor_npz), preset="seed", gain=0.54,
                                                                   out=tmp_path / "lib_id"))
    assert capsys.readouterr() == ("", "")
    assert (tmp_path / "lib_est" / "estimation.json").read_text() == (tmp_path / "cli_est" / "estimation.json").read_text()
    assert (tmp_path / "lib_est" / "estimates.csv").read_bytes() == (tmp_path / "cli_est" / "estimates.csv").read_bytes()
    assert (tmp_path / "lib_id" / "identification.json").read_text() == (
        tmp_path / "cli_id" / "identification.json").read_text()
    assert est.report == json.loads((tmp_path / "lib_est" / "estimation.json").read_text())
    assert est.samples == 1500 and ident.samples == 1500 and ident.gain == 0.54
    assert ident.report["adaptive"]["gain"] == 0.54 and ident.report["preset"] == "seed"


def test_library_motor_job_checks_before_any_work(motor_npz: Path, tmp_path: Path):
    from teleop_mj import motor_estimate, motor_identify

    with pytest.raises(ConfigError, match=r"^--q must be a finite number > 0, got 0\.0$"):
        motor_estimate.estimate(motor_estimate.EstimateOptions(input=str(motor_npz), q=0.0, out=tmp_path / "e"))
    with pytest.raises(ConfigError, match=r"^--lam must be in \(0, 1\], got 1\.5$"):
        motor_identify.identify(motor_identify.IdentifyOptions(input=str(motor_npz), lam=1.5, out=tmp_path / "i"))
    assert not (tmp_path / "e").exists() and not (tmp_path / "i").exists()


# --- the hybrid analysis's config checks, in the library --------------------------------------------------

HYBRID = CONFIGS / "hybrid_pp.yaml"
REFUSED = [
    (["channel.delay=5", "channel.delay_back=7"],
     "channel.delay_back: the hybrid analysis takes one constant delay both ways (got 5 and 7)"),
    (["channel.loss=0.1"], "channel: the hybrid analysis is for a constant delay (no jitter, loss or burst)"),
    (["architecture={type: scattering_pp}", "channel.delay=10"],
     "architecture.type: the hybrid analysis covers four_channel, pp, pf (got 'scattering_pp')"),
]


@pytest.mark.parametrize("overrides, message", REFUSED, ids=["delay_back", "not_ideal", "architecture"])
def test_hybrid_checks_live_in_the_library_with_the_commands_messages(overrides, message, tmp_path: Path, capsys):
    exp = config.load(HYBRID, overrides)
    with pytest.raises(ConfigError) as caught:
        analysis.check_experiment(exp)
    assert str(caught.value) == message
    with pytest.raises(ConfigError) as caught:  # the library entry point refuses it too
        analysis.analyze_experiment(exp, analysis.frequency_grid(fmin=0.1, fmax=10.0, points=4))
    assert str(caught.value) == message
    out = tmp_path / "o"
    assert main(["hybrid", str(HYBRID), *[a for o in overrides for a in ("--set", o)], "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"teleop-mj: error: {message}\n"
    assert not out.exists()


@pytest.mark.parametrize("overrides", [[], ["channel.delay=5", "channel.delay_back=5"],
                                       ["architecture.type=four_channel"]])
def test_hybrid_checks_accept_what_the_analysis_models(overrides):
    exp = config.load(HYBRID, overrides)
    assert analysis.check_experiment(exp) is None
    assert exp.architecture.type in analysis.HYBRID_ARCHITECTURES
