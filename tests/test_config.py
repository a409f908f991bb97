"""Strict configs: every bad key is named, YAML is loaded safely, extends and --set work."""
from __future__ import annotations

from pathlib import Path

import re

import pytest

from teleop_mj import config
from teleop_mj.errors import ConfigError
from conftest import CONFIGS

BASE = {"architecture": {"type": "four_channel"}}


def _err(data: dict) -> str:
    with pytest.raises(ConfigError) as info:
        config.load_dict(data)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize(
    "data,key",
    [
        ({"master": {"mass": -1.0, "damping": 5.0}}, "master.mass"),
        ({"master": {"mass": 0.0, "damping": 5.0}}, "master.mass"),
        ({"slave": {"mass": 2.0, "damping": -1.0}}, "slave.damping"),
        ({"sim": {"dt": 0.0}}, "sim.dt"),
        ({"sim": {"dt": -0.001}}, "sim.dt"),
        ({"sim": {"duration": "long"}}, "sim.duration"),
        ({"sim": {"seed": 1.5}}, "sim.seed"),
        ({"sim": {"dt": float("nan")}}, "sim.dt"),
        ({"channel": {"delay": -1}}, "channel.delay"),
        ({"channel": {"delay": 2.5}}, "channel.delay"),
        ({"channel": {"dleay": 3}}, "channel.dleay"),
        ({"environment": {"type": "glass"}}, "environment.type"),
        ({"environment": {"stiffness": 0.0}}, "environment.stiffness"),
        ({"operator": {"type": "pid", "kp": "stiff"}}, "operator.kp"),
        ({"operator": {"type": "force", "profile": {"type": "sawtooth"}}}, "operator.profile.type"),
        ({"operator": {"type": "robot"}}, "operator"),
        ({"architecture": {"type": "four_channel", "gamma": 1.5}}, "architecture.gamma"),
        ({"architecture": {"type": "four_channel", "b_m": -1.0}}, "architecture.b_m"),
        ({"architecture": {"type": "four_channel", "c2": 1.0}}, "architecture.c2"),
        ({"architecture": {"type": "pp", "gamma": 0.5}}, "architecture.gamma"),
        ({"architecture": {"type": "warp_drive"}}, "architecture.type"),
        ({"architecture": {"type": "four_channel"}, "extra_section": {}}, "extra_section"),
        ({"sim": {"bound": True}}, "sim.bound"),
    ],
)
def test_bad_values_are_rejected_naming_the_key(data, key):
    msg = _err({**BASE, **data})
    assert msg.startswith(key), msg


def test_missing_architecture_is_named():
    assert _err({}).startswith("architecture")


def test_shorthands_and_defaults():
    exp = config.load_dict({"architecture": "pp", "operator": {"type": "pid", "reference": "step"}})
    assert exp.architecture.type == "pp"
    assert exp.operator.reference.type == "step"
    assert exp.sim.dt == 0.001 and exp.master.mass == 0.5 and exp.slave.damping == 10.0


def test_config_is_frozen():
    exp = config.load_dict(BASE)
    with pytest.raises(Exception):
        exp.sim.dt = 0.01  # type: ignore[misc]


def test_unsafe_yaml_tag_is_an_error_never_executed(tmp_path: Path):
    marker = tmp_path / "pwned"
    f = tmp_path / "evil.yaml"
    f.write_text(f"architecture: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load(f)
    assert not marker.exists()


def test_duplicate_keys_are_rejected(tmp_path: Path):
    f = tmp_path / "dup.yaml"
    f.write_text("architecture: pp\nchannel:\n  delay: 1\nchannel:\n  delay: 2\n")
    with pytest.raises(ConfigError, match="channel: duplicate key"):
        config.load(f)


def test_extends_merges_and_child_wins(tmp_path: Path):
    (tmp_path / "base.yaml").write_text("sim: {duration: 3.0, seed: 4}\narchitecture: {type: pp, k_s: 50.0}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\nsim: {duration: 5.0}\n")
    exp = config.load(tmp_path / "child.yaml")
    assert exp.sim.duration == 5.0 and exp.sim.seed == 4 and exp.architecture.k_s == 50.0
    assert exp.name == "child"


def test_extends_with_another_type_replaces_the_section(tmp_path: Path):
    (tmp_path / "base.yaml").write_text("architecture: pp\noperator: {type: pid, kp: 10.0}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\noperator: {type: force}\n")
    assert config.load(tmp_path / "child.yaml").operator.type == "force"


def test_extends_cycle(tmp_path: Path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        config.load(tmp_path / "a.yaml")


def test_set_overrides_any_key():
    path = CONFIGS / "fig03_four_channel_contact_sine.yaml"
    exp = config.load(path, ["channel.delay=400", "architecture.gamma=0.5", "operator.reference.type=step"])
    assert exp.channel.delay == 400 and exp.architecture.gamma == 0.5
    assert exp.operator.reference.type == "step"
    with pytest.raises(ConfigError, match="^channel.delya: unknown key"):
        config.load(path, ["channel.delya=4"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        config.load(path, ["channel.delay"])
    with pytest.raises(ConfigError, match="^master.mass: Input should be greater than 0"):
        config.load(path, ["master.mass=-2"])


def test_resolved_yaml_round_trips(tmp_path: Path):
    exp = config.load(CONFIGS / "fig04_four_channel_contact_step.yaml")
    f = tmp_path / "resolved.yaml"
    f.write_text(config.to_yaml(exp))
    assert config.load(f).model_dump() == exp.model_dump()


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_config_is_valid_and_described(path: Path):
    exp = config.load(path)
    assert exp.description, f"{path.name} needs a description (what seed figure or effect it shows)"


def test_yaml_1_2_floats_are_numbers(tmp_path: Path):
    """PyYAML alone reads ``1e5`` as a string; an experiment file means the number."""
    f = tmp_path / "e.yaml"
    f.write_text("architecture: pp\nsim: {duration: 2e0}\nenvironment: {stiffness: 3e3}\n")
    exp = config.load(f, ["slave.mass=2.5E0"])
    assert exp.sim.duration == 2.0 and exp.environment.stiffness == 3000.0 and exp.slave.mass == 2.5


def test_extends_a_list_in_order(tmp_path: Path):
    (tmp_path / "a.yaml").write_text("sim: {duration: 3.0, seed: 1}\n")
    (tmp_path / "b.yaml").write_text("sim: {seed: 2}\narchitecture: pp\n")
    (tmp_path / "c.yaml").write_text("extends: [a.yaml, b.yaml]\nsim: {dt: 0.002}\n")
    exp = config.load(tmp_path / "c.yaml")
    assert (exp.sim.duration, exp.sim.seed, exp.sim.dt) == (3.0, 2, 0.002)


# ------------------------------------------------------------------------------------------------------
# Swapping a section by its type: --set goes through the rule of extends (issue 12.2)

FIG03 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
FIG05 = CONFIGS / "fig05_four_channel_noise.yaml"
TRACE = CONFIGS / "channel_trace_pp.yaml"


def _same_as_child(tmp_path: Path, parent: Path, sets: list[str], child: str) -> config.Experiment:
    """``load(parent, sets)`` equals a child file that extends ``parent`` with the YAML ``child``."""
    f = tmp_path / parent.name  # same stem, so the same default name
    f.write_text(f"extends: {parent}\n{child}")
    by_set = config.load(parent, sets)
    assert by_set.model_dump() == config.load(f).model_dump()
    return by_set


@pytest.mark.parametrize("parent,section,sets,child", [
    (FIG03, "architecture", ["architecture.type=pp"], "architecture: {type: pp}\n"),
    (FIG03, "architecture", ["architecture.k_s=25.0", "architecture.type=pf"], "architecture: {type: pf, k_s: 25.0}\n"),
    (FIG03, "operator", ["operator.profile.amplitude=3.0", "operator.type=force", "operator.profile.type=step"],
     "operator: {type: force, profile: {type: step, amplitude: 3.0}}\n"),
    (FIG03, "operator.reference", ["operator.reference.type=step"], "operator: {reference: {type: step}}\n"),
    (FIG05, "sensors.slave.estimator", ["sensors.slave.estimator.type=kf", "sensors.slave.estimator.q=50.0"],
     "sensors: {slave: {estimator: {type: kf, q: 50.0}}}\n"),
    (TRACE, "channel.jitter", ["channel.jitter.type=uniform", "channel.jitter.max=3"],
     "channel: {jitter: {type: uniform, max: 3}}\n"),
    (FIG03, "environment", ["environment.type=force", "environment.profile.type=constant",
                            "environment.profile.value=2.0"],
     "environment: {type: force, profile: {type: constant, value: 2.0}}\n"),
], ids=["architecture", "architecture+key", "operator+profile", "reference", "estimator", "jitter", "environment"])
def test_set_type_swaps_the_section_as_extends_does(tmp_path: Path, parent, section, sets, child):
    new, old = _same_as_child(tmp_path, parent, sets, child), config.load(parent)
    for part in section.split("."):
        new, old = getattr(new, part), getattr(old, part)
    assert new.type != old.type  # the section was swapped, not left alone


def test_swapped_section_has_the_new_types_defaults_and_nothing_of_the_old():
    """fig03 is a transparent four-channel; ``architecture.type=pp`` is plain PP's defaults, plus k_s."""
    pp = config.load(FIG03, ["architecture.type=pp"]).architecture
    assert pp.model_dump() == config.load_dict({"architecture": "pp"}).architecture.model_dump()
    pf = config.load(FIG03, ["architecture.k_s=25.0", "architecture.type=pf"]).architecture  # any order
    assert pf.k_s == 25.0 and pf.b_m == 0.0 and pf.force_gain == 1.0  # PF's defaults (its C_m is off)
    # fig05 low-passes its differences at 20 Hz: the Kalman filter does not inherit the cutoff.
    kf = config.load(FIG05, ["sensors.slave.estimator.type=kf"]).sensors
    assert kf.slave.estimator.type == "kf" and kf.slave.estimator.cutoff_hz is None
    assert kf.master.estimator.cutoff_hz == 20.0  # the other side is not touched
    # The PID's gains do not follow the operator to force: they would be unknown keys.
    assert config.load(FIG03, ["operator.type=force"]).operator.profile.value == 0.0
    # A trace's file does not stay behind when the jitter becomes uniform.
    assert config.load(TRACE, ["channel.jitter.type=uniform", "channel.jitter.max=3"]).channel.jitter.file is None


def test_restating_the_current_type_edits_the_section():
    """Only a *change* of type swaps: ``architecture.type=four_channel`` on fig03 keeps transparent, gamma."""
    same = config.load(FIG03, ["architecture.type=four_channel", "architecture.gamma=0.5"]).architecture
    assert same.transparent is True and same.gamma == 0.5
    assert config.load(FIG03, ["architecture.type=four_channel"]) == config.load(FIG03)
    # The last value of a repeated type key is the one that counts (pp then back to four_channel: no swap).
    assert config.load(FIG03, ["architecture.type=pp", "architecture.type=four_channel"]) == config.load(FIG03)


def test_set_type_on_a_shorthand_section():
    data = config.apply_overrides({"architecture": "pp"}, [("architecture.type", "pf"), ("architecture.k_s", 5.0)])
    assert data["architecture"] == {"type": "pf", "k_s": 5.0}
    data = config.apply_overrides({"architecture": "pp"}, [("architecture.k_s", 5.0)])
    assert data["architecture"] == {"type": "pp", "k_s": 5.0}


def test_cli_run_with_a_swapped_architecture_is_the_extends_run(tmp_path: Path):
    """``run fig03 --set architecture.type=pp`` runs plain PP (before: "architecture.transparent: unknown
    key"), and its metrics equal those of a child file that extends fig03 with ``architecture: {type: pp}``."""
    import json

    from teleop_mj.cli import main
    from teleop_mj.core.loop import simulate

    sets = ["architecture.type=pp", "sim.duration=2.0"]  # contact from t = 1.47 s (sin(0.2 pi t) = 0.8)
    out = tmp_path / "run"
    assert main(["run", str(FIG03), *sum((["--set", s] for s in sets), []), "--out", str(out), "--no-rrd",
                 "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {FIG03}\narchitecture: {{type: pp}}\nsim: {{duration: 2.0}}\n")
    ref = simulate(config.load(child)).metrics
    assert metrics["contact_samples"] > 0 and metrics["contact_samples"] == ref["contact_samples"]
    for key in ("contact_force_rmse", "position_rmse", "max_penetration"):
        assert metrics[key] == ref[key], key
    # And it is not the four-channel run: PP has no force channel, so its contact force error is larger.
    four = simulate(config.load(FIG03, ["sim.duration=2.0"])).metrics
    assert metrics["contact_force_rmse"] > 2 * four["contact_force_rmse"]
    assert config.load(out / "config.yaml").architecture.type == "pp"


# ------------------------------------------------------------------------------------------------------
# Config-reading faults: one line, exit 2, never a traceback or a hang (issue 13.2)


def _cli_error(capsys, argv: list[str]) -> str:
    from teleop_mj.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert len(lines[0]) < 300, lines[0]  # a readable line, not a 40 000-character value
    return lines[0]


def _nested(kind: str, depth: int) -> str:
    return "[" * depth + "]" * depth if kind == "list" else "{a: " * depth + "1" + "}" * depth


_BAD_FILES = [
    ("latin1.yaml", "architecture: pp\ndescription: 'caf\xe9'\n".encode("latin-1"), "not UTF-8 text (byte 0xe9"),
    ("deep_list.yaml", f"architecture: pp\nx: {_nested('list', 20_000)}\n", "line 2: nested deeper than 32 levels"),
    ("deep_map.yaml", f"architecture: pp\nx: {_nested('map', 20_000)}\n", "line 2: nested deeper than 32 levels"),
    ("list_key.yaml", "architecture: pp\n[a, b]: 1\n", "[a, b]: a key must be a name, not a list (line 2)"),
    ("map_key.yaml", "architecture: pp\n? {a: 1}\n: 2\n", "{a: 1}: a key must be a name, not a mapping (line 2)"),
    ("list_type.yaml", "architecture: {type: [a]}\n", "architecture.type: must be the name of a registered"),
    ("op_type.yaml", "architecture: pp\noperator: {type: [a]}\n", "operator.type: must be one of 'pid', 'force'"),
    # 10^5 leaves through four levels of aliases of a 10-element list (the "billion laughs" pattern).
    ("aliases.yaml", "architecture: pp\na: &a [1, 2, 3, 4, 5, 6, 7, 8, 9, 0]\n"
     + "".join(f"{n}: &{n} [{', '.join([f'*{p}'] * 10)}]\n" for p, n in zip("abcd", "bcde")),
     "more than 100000 values (aliases counted in full)"),
    ("extends_dir.yaml", "extends: .\narchitecture: pp\n", "extends: "),
    ("extends_nul.yaml", 'extends: "a\\0b"\narchitecture: pp\n', "cannot read"),
    ("extends_missing.yaml", "extends: nope.yaml\narchitecture: pp\n", "nope.yaml: no such file"),
]


@pytest.mark.parametrize("name,text,needle", _BAD_FILES, ids=[c[0] for c in _BAD_FILES])
def test_a_bad_config_file_is_one_line(tmp_path: Path, capsys, name, text, needle):
    f = tmp_path / name
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    line = _cli_error(capsys, ["validate", str(f)])
    assert needle in line, line
    if name.startswith("extends_dir"):
        assert line.endswith(": not a regular file"), line


def test_config_size_limit_is_exact(tmp_path: Path, capsys):
    """MAX_CONFIG_BYTES is accepted, one byte more is refused before it is parsed, for a parent too."""
    body = "architecture: pp\n"
    ok = tmp_path / "ok.yaml"
    ok.write_text(body + "#" * (config.MAX_CONFIG_BYTES - len(body) - 1) + "\n")
    assert ok.stat().st_size == config.MAX_CONFIG_BYTES
    assert config.load(ok).architecture.type == "pp"
    big = tmp_path / "big.yaml"
    big.write_text(ok.read_text() + "\n")
    child = tmp_path / "child.yaml"
    child.write_text("extends: big.yaml\n")
    line = _cli_error(capsys, ["validate", str(child)])
    assert line.endswith(f"extends: {big}: {config.MAX_CONFIG_BYTES + 1} bytes, over the limit of "
                         f"{config.MAX_CONFIG_BYTES} bytes"), line


def test_depth_limit_is_exact():
    """MAX_DEPTH levels parse; one more is refused, also when reached through an alias."""
    assert config.parse_yaml(_nested("list", config.MAX_DEPTH)) == eval(_nested("list", config.MAX_DEPTH))
    with pytest.raises(ConfigError, match="nested deeper than 32 levels"):
        config.parse_yaml(_nested("list", config.MAX_DEPTH + 1))
    half = config.MAX_DEPTH // 2
    alias = lambda outer: f"a: &x {_nested('list', half)}\nb: {'[' * outer}*x{']' * outer}\n"  # noqa: E731
    assert config.parse_yaml(alias(half - 1))["b"]  # 1 (top mapping) + 15 + 16 (the anchor) = 32 levels
    with pytest.raises(ConfigError, match=r"nested deeper than 32 levels \(through alias \*x\)"):
        config.parse_yaml(alias(half))  # 33


@pytest.mark.parametrize("special", ["/dev/zero", "fifo", "trace"])
def test_special_files_are_refused_before_reading(tmp_path: Path, special):
    """``extends: /dev/zero`` would read forever and a FIFO block forever: both are refused on the open
    descriptor, as is a delay trace on a device (a subprocess, so that a regression is a timeout)."""
    import os
    import subprocess
    import sys

    from conftest import ROOT

    target = special
    if special == "fifo":
        target = str(tmp_path / "parent.yaml")
        os.mkfifo(target)
    f = tmp_path / "c.yaml"
    if special == "trace":
        f.write_text("architecture: pp\nchannel: {jitter: {type: trace, file: /dev/zero}}\n")
        expect = "channel.jitter.file: /dev/zero: not a regular file"
    else:
        f.write_text(f"extends: {target}\narchitecture: pp\n")
        expect = f"extends: {target}: not a regular file"
    proc = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "validate", str(f)], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2 and proc.stderr == f"teleop-mj: error: {expect}\n", proc.stderr


@pytest.mark.parametrize("args,needle", [
    (["--set", "architecture.type=[a]"], "architecture.type: must be the name of a registered architecture (got [a])"),
    (["--set", "operator.type=[a]"], "operator.type: must be one of 'pid', 'force', 'replay', 'arm', 'udp' (got [a])"),
    (["--set", "architecture=[a]"], "architecture: must be a mapping with a type, or a type (got [a])"),
    (["--set", "sim={[a]: 1}"], "sim: cannot parse value '{[a]: 1}' ([a]: a key must be a name, not a list"),
    (["--set", f"sim.dt={_nested('list', 20_000)}"], "sim.dt: cannot parse value '[[[["),
])
def test_bad_set_values_are_one_line(capsys, args, needle):
    line = _cli_error(capsys, ["validate", str(FIG03), *args])
    assert needle in line, line


@pytest.mark.parametrize("grid,needle", [
    ("architecture.type=[a]", "--grid architecture.type: a type is a name, not '[a]'"),
    ("architecture.type=pp,[a]", "--grid architecture.type: a type is a name, not '[a]'"),
    ("operator.type=pid,~", "--grid operator.type: a type is a name, not 'null'"),
    ("sim={[a]: 1}", "--grid sim: cannot parse value '{[a]: 1}' ([a]: a key must be a name, not a list"),
    (f"sim.dt={_nested('list', 20_000)}", "nested deeper than 32 levels"),
])
def test_bad_grid_values_are_one_line_and_write_nothing(tmp_path: Path, capsys, grid, needle):
    out = tmp_path / "sweep"
    line = _cli_error(capsys, ["sweep", str(FIG03), "--grid", grid, "--workers", "1", "--out", str(out)])
    assert needle in line, line
    assert not out.exists()


def test_a_file_name_is_not_a_name_key(tmp_path: Path, capsys):
    """``my run.yaml`` sets no ``name``: it is named ``my_run`` (runs/my_run/), not "name: String should
    match pattern"; a ``name`` the user wrote is still checked."""
    f = tmp_path / "my run (2).yaml"
    f.write_text("architecture: pp\nsim: {duration: 0.01}\n")
    assert config.load(f).name == "my_run__2_"
    assert config.default_name(tmp_path / ".hidden.yaml") == "_.hidden"
    from teleop_mj.cli import main

    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    assert config.load(out / "config.yaml").name == "my_run__2_"
    f.write_text("architecture: pp\nname: my run\n")
    assert _cli_error(capsys, ["validate", str(f)]).startswith("teleop-mj: error: name: String should match")


@pytest.mark.parametrize("key", ["environment.position", "architecture.c_mf"])
def test_nan_on_an_unbounded_float_is_not_finite(tmp_path: Path, key):
    """Issue 13.12: a float field with no bound (no gt/ge check to trip over NaN) still refuses NaN, by
    the finite check; an infinity check alone would let NaN through (nan != inf)."""
    section, field = key.split(".")
    f = tmp_path / "nan.yaml"
    f.write_text(f"extends: {FIG03}\n{section}: {{{field}: .nan}}\n")
    with pytest.raises(ConfigError, match=rf"^{key}: must be finite \(got nan\)$"):
        config.load(f)
    with pytest.raises(ConfigError, match=rf"^{key}: must be finite \(got nan\)$"):
        config.load(FIG03, [f"{key}=.nan"])
    with pytest.raises(ConfigError, match=rf"^{key}: must be finite \(got -inf\)$"):
        config.load(FIG03, [f"{key}=-.inf"])
    assert getattr(getattr(config.load(FIG03, [f"{key}=-0.25"]), section), field) == -0.25  # unbounded indeed


def test_restating_the_type_in_a_child_edits_the_section(tmp_path: Path):
    """The rule behind seed figure 6's fix: a child that re-states a section's type edits it key by key
    (as ``--set`` of the same type does), so "raw differences" over a low-passed parent must say
    ``cutoff_hz: null``; a section that starts as ``{type: difference}`` is raw."""
    (tmp_path / "base.yaml").write_text("architecture: pp\nsensors: {slave: {estimator: {type: difference, "
                                        "cutoff_hz: 20.0}}}\n")
    (tmp_path / "same.yaml").write_text("extends: base.yaml\nsensors: {slave: {estimator: {type: difference}}}\n")
    (tmp_path / "raw.yaml").write_text("extends: base.yaml\nsensors: {slave: {estimator: {type: difference, "
                                       "cutoff_hz: null}}}\n")
    assert config.load(tmp_path / "same.yaml").sensors.slave.estimator.cutoff_hz == 20.0
    assert config.load(tmp_path / "raw.yaml").sensors.slave.estimator.cutoff_hz is None
    fresh = config.load_dict({"architecture": "pp", "sensors": {"slave": {"estimator": {"type": "difference"}}}})
    assert fresh.sensors.slave.estimator.cutoff_hz is None
    from teleop_mj.estimation.estimators import make_estimator

    est = make_estimator("difference", dt=0.001, cutoff_hz=fresh.sensors.slave.estimator.cutoff_hz)
    est.reset(0.0)
    assert est.update(1e-3) == (1e-3, 1.0, 1000.0)  # v = dy/dt, a = dv/dt: nothing filtered


@pytest.mark.parametrize("text", ["1:30", "1:2", "-1:30.5"])
def test_a_base_60_number_is_not_a_number(text):
    """YAML 1.1 reads ``1:30`` as 90 (base 60); a config means no such thing: the schema refuses the text."""
    with pytest.raises(ConfigError, match=rf"^environment\.stiffness: Input should be a valid number \(got '{re.escape(text)}'\)"):
        config.load(CONFIGS / "pp_contact_sine.yaml", [f"environment.stiffness={text}"])
    assert config.loading.parse_yaml("90") == 90 and config.loading.parse_yaml("1.5e3") == 1500.0
