"""Layers (issue 14): the package is layered by folders and an import only points down.

Layer order, lowest first (README, "Layout"): errors < config < estimation < core < analysis < motor < output
< io < apps < cli. ``teleop_mj/jit.py`` (how kernels are compiled, imports nothing of the package) is layer
``errors``; ``teleop_mj/__init__.py`` is the lazy facade (it imports only ``errors`` when loaded).

* Every ``import`` / ``from`` of the package (parsed with :mod:`ast`, those inside functions too, relative
  ones resolved, string literals given to ``importlib.import_module``) names a module of its own layer or a
  lower one.
* The module-level imports have no cycle.
* Only ``cli/`` imports :mod:`argparse` or calls ``build_parser``; output never imports the loop.
* What the commands did themselves is in the library and gives the same outputs: the run directory
  (:mod:`teleop_mj.io.run_dir`), the motor jobs of the gallery (:mod:`teleop_mj.apps.motor_estimate`,
  :mod:`teleop_mj.apps.motor_identify`), the hybrid analysis's config checks
  (:func:`teleop_mj.analysis.hybrid.check_experiment`).
"""
from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.analysis import hybrid as analysis
from teleop_mj.motor import dc_motor as dm
from teleop_mj.cli import build_parser, main
from teleop_mj.errors import ConfigError
from conftest import CONFIGS, ROOT

PACKAGE = ROOT / "teleop_mj"

#: The layers, lowest first: a module may import its own layer or a lower one.
LAYERS = ("errors", "config", "estimation", "core", "analysis", "motor", "output", "io", "apps", "cli")
#: Modules outside a layer folder, and their layer.
LOOSE = {"teleop_mj.errors": "errors", "teleop_mj.jit": "errors",
         "teleop_mj.__main__": "cli"}
#: The top-level package: a lazy facade any module may import (it loads only ``errors``).
FACADE = "teleop_mj"


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name of the package (None for the facade and names outside it)."""
    if module == FACADE or not module.startswith(FACADE + "."):
        return None
    for loose, layer in LOOSE.items():
        if module == loose or module.startswith(loose + "."):
            return layer
    folder = module.split(".")[1]
    if folder not in LAYERS:
        raise AssertionError(f"{module}: not in a layer folder ({', '.join(LAYERS[1:])}) nor in LOOSE")
    return folder


def imported(source: str, module: str, *, top_level_only: bool = False) -> list[str]:
    """Every dotted name ``source`` (module ``module``) imports: ``import``, ``from ... import`` (relative
    too: ``from X import name`` gives X and X.name) and string literals given to ``importlib.import_module``
    / ``__import__``. ``top_level_only``: only the imports run when the module is loaded (not those in
    functions, classes' methods or ``if TYPE_CHECKING:`` blocks)."""
    is_package = module.count(".") == 0 or (PACKAGE / Path(*module.split(".")[1:]) / "__init__.py").exists()
    package = module if is_package else module.rsplit(".", 1)[0]
    found: list[str] = []

    def visit(node: ast.AST, nested: bool) -> None:
        if top_level_only and nested:
            return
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
        found.extend(names)
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) or (
                isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test))
            visit(child, inner)

    visit(ast.parse(source), False)
    return found


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        yield path, ".".join(rel.parts).removesuffix(".__init__")


MODULES = {module: path for path, module in _modules()}


def resolve(name: str) -> str | None:
    """The package module a dotted import name lands in (the longest prefix that is a module), or None."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in MODULES:
            return ".".join(parts[:n])
    return None


def violations(source: str, module: str) -> list[str]:
    """``importer -> imported (layer)`` for each import of ``source`` that points to a higher layer."""
    mine = LAYERS.index(layer_of(module))
    bad = []
    for name in imported(source, module):
        target = resolve(name)
        if target is None or target == module:
            continue
        layer = layer_of(target)
        if layer is not None and LAYERS.index(layer) > mine:
            bad.append(f"{target} ({layer})")
    return sorted(set(bad))


def _build_parser_calls(source: str) -> int:
    n = 0
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            func = node.func
            if (isinstance(func, ast.Name) and func.id == "build_parser") or (
                    isinstance(func, ast.Attribute) and func.attr == "build_parser"):
                n += 1
    return n


def test_the_checks_see_every_form_of_import_and_call():
    """The scanner itself: each form is caught (a scanner that finds nothing would pass anything)."""
    mod = "teleop_mj.core.channel"
    assert violations("import teleop_mj.cli", mod) == ["teleop_mj.cli (cli)"]
    assert violations("def f():\n    from teleop_mj import cli\n", mod) == ["teleop_mj.cli (cli)"]
    assert violations("def f():\n    from teleop_mj.output.recording import write_rrd\n", mod) == [
        "teleop_mj.output.recording (output)"]
    assert "teleop_mj.analysis.hybrid (analysis)" in violations("from ..analysis import hybrid", mod)
    assert violations("from . import plant, sensors\nfrom teleop_mj import config, sim, errors", mod) == []
    assert violations("import importlib\nimportlib.import_module('teleop_mj.apps.gallery')", mod) == [
        "teleop_mj.apps.gallery (apps)"]
    assert violations("from teleop_mj.config import Experiment\nimport teleop_mj", "teleop_mj.config.loading") == []
    assert violations("from teleop_mj.core.couplings import spec_of", "teleop_mj.config.loading") == [
        "teleop_mj.core.couplings (core)"]
    assert violations("from teleop_mj.io.outputs import staged", "teleop_mj.output.scene") == [
        "teleop_mj.io.outputs (io)"]
    assert imported("def f():\n    import teleop_mj.core.loop\n", mod, top_level_only=True) == []
    assert imported("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import teleop_mj.core.loop\n", mod,
                    top_level_only=True) == ["typing", "typing.TYPE_CHECKING"]
    assert imported("try:\n    import teleop_mj.core.loop\nexcept ImportError:\n    pass\n", mod,
                    top_level_only=True) == ["teleop_mj.core.loop"]
    assert layer_of("teleop_mj.core.couplings.tdpa") == "core" and layer_of("teleop_mj.apps.sweep.grid") == "apps"
    assert _build_parser_calls("from teleop_mj import cli\ndef f():\n    cli.build_parser().parse_args([])") == 1
    assert _build_parser_calls("build_parser('run')") == 1 and _build_parser_calls("x = build_parser") == 0


def test_every_module_is_in_a_layer():
    assert len(MODULES) > 60, "the package was not found"
    layers = {module: layer_of(module) for module in MODULES if module != FACADE}
    assert set(layers.values()) == set(LAYERS), "a layer has no module (or the map is stale)"
    assert {m for m, layer in layers.items() if layer == "cli"} >= {"teleop_mj.cli", "teleop_mj.cli.commands.run"}


def test_imports_only_point_down_the_layers():
    offenders = {module: bad for module, path in MODULES.items() if module != FACADE
                 and (bad := violations(path.read_text(), module))}
    assert not offenders, f"imports of a higher layer: {offenders}"


def test_the_facade_loads_only_errors():
    """``teleop_mj/__init__.py`` may name any layer lazily, but loads nothing but ``errors`` itself."""
    names = {resolve(n) for n in imported(MODULES[FACADE].read_text(), FACADE, top_level_only=True)} - {None}
    assert names == {"teleop_mj.errors"}


def _module_graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in MODULES.items():
        targets = {resolve(n) for n in imported(path.read_text(), module, top_level_only=True)}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def test_no_import_cycle_at_module_level():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]  # the finder finds
    assert _cycles({"a": {"b"}, "b": set()}) == []
    graph = _module_graph()
    assert "teleop_mj.core.plant" in graph["teleop_mj.core.loop"]  # the graph is not empty
    assert not _cycles(graph)


def test_only_the_cli_parses_arguments():
    """No module outside ``cli/`` imports argparse or calls ``build_parser``."""
    offenders = {}
    for module, path in MODULES.items():
        if layer_of(module) == "cli":
            continue
        source = path.read_text()
        if "argparse" in imported(source, module) or _build_parser_calls(source):
            offenders[module] = "argparse/build_parser"
    assert not offenders, offenders
    assert _build_parser_calls(MODULES["teleop_mj.cli"].read_text()) >= 1  # the scan does see cli's own calls


def test_output_never_imports_the_loop():
    """The recorder and the figures take what they need from :mod:`teleop_mj.core.signals`, not the loop."""
    for module, path in MODULES.items():
        if layer_of(module) in ("output", "io"):
            names = {resolve(n) for n in imported(path.read_text(), module)}
            assert "teleop_mj.core.loop" not in names, module


def test_the_config_sees_every_architecture_without_importing_one():
    """config -> couplings is no import: the couplings register their models into the config's registry."""
    from teleop_mj.config import registry
    from teleop_mj.core import couplings

    expected = {name: spec.config for name, spec in couplings.registered().items()}
    assert registry.models() == expected
    with pytest.raises(KeyError) as caught:
        registry.config_model("nope")
    assert caught.value.args[0] == f"unknown architecture 'nope' (one of: {', '.join(sorted(expected))})"
    with pytest.raises(ConfigError, match=r"^architecture.type: unknown architecture 'nope' \(one of: four_channel, "):
        config.load_dict({"architecture": {"type": "nope"}})


def test_run_writes_its_directory_through_the_library():
    from teleop_mj.io import run_dir
    from teleop_mj.cli.commands import run

    assert run.write_outputs is run_dir.write_outputs and run.RUN_FILES == run_dir.RUN_FILES
    assert run_dir.RUN_FILES == ("recording.rrd", "trace.npz", "metrics.json", "config.yaml")


# --- the gallery's motor jobs: the same options as the command line it shows ---------------------------

@pytest.mark.parametrize("simulated", [True, False])
@pytest.mark.parametrize("command", ["estimate", "identify"])
def test_gallery_motor_options_equal_the_parsed_command_line(command: str, simulated: bool, tmp_path: Path):
    """The options the gallery passes to the library are those ``teleop-mj`` parses from the arguments the
    gallery's index shows (:func:`teleop_mj.apps.gallery._motor_argv`), field by field."""
    from teleop_mj.apps import gallery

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
    from teleop_mj.apps import motor_estimate
    from teleop_mj.apps import motor_identify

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
    from teleop_mj.apps import motor_estimate
    from teleop_mj.apps import motor_identify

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


def test_a_fresh_process_loading_a_config_sees_every_architecture():
    """Importing the config alone loads no coupling; the first look-up imports the providers named in
    ``teleop_mj.ARCHITECTURE_PROVIDERS``, so ``config.load`` works whatever was imported before."""
    import os
    import subprocess
    import sys

    code = ("import sys\nfrom teleop_mj import config\n"
            "before = [m for m in sys.modules if m.startswith('teleop_mj.core.couplings') or m == 'teleop_mj.core.loop']\n"
            "e = config.load('configs/channel_tdpa_pf.yaml')\n"
            "print(before, e.architecture.type, 'teleop_mj.core.couplings' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[]", "tdpa_pf", "True"]
