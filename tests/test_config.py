"""Strict configs: every bad key is named, YAML is loaded safely, extends and --set work."""
from __future__ import annotations

from pathlib import Path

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
