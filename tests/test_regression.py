"""CI's guard on contact-force and position error: every shipped config against tests/regression.json.

Refresh on purpose with ``teleop-mj regress --update`` (and say why in the commit).
"""
from __future__ import annotations

import json

import pytest

from teleop_mj.cli.commands.regress import REGRESSION_FILE, compare, measure, shipped_configs

STORED = json.loads(REGRESSION_FILE.read_text())


def test_every_shipped_config_has_an_entry():
    missing = [p.stem for p in shipped_configs() if p.stem not in STORED]
    assert not missing, f"run `teleop-mj regress --update` for {missing}"


@pytest.mark.parametrize("path", shipped_configs(), ids=lambda p: p.stem)
def test_metrics_match_the_regression_file(path):
    if path.stem not in STORED:
        pytest.fail(f"{path.stem} missing from {REGRESSION_FILE.name}")
    problems = compare(STORED[path.stem], measure(path))
    assert not problems, "; ".join(problems)


def test_the_guard_can_fail():
    entry = dict(next(iter(STORED.values())))
    key = "position_rmse"
    changed = dict(entry, **{key: entry[key] * 1.01})
    assert compare(entry, changed) and not compare(entry, dict(entry))
