"""The one signal table (:mod:`teleop_mj.core.signals`): complete, equal to the rules it replaced, and the
source of what the recorder, the figures and the docs say about a signal."""
from __future__ import annotations

import re

import pytest

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.core import signals
from teleop_mj.output import plotting, recording
from teleop_mj.core.loop import BASE_SIGNALS, MEASURED_SIGNALS, simulate
from conftest import ROOT

UNITS = {"m", "m/s", "m/s^2", "N", "J", "sqrt(W)", "s", "samples", "W", "N/m", "N s/m", "rad", "1"}  # 1: a flag or a count


def reference_panel(name: str) -> str:
    """The recorder's panel rule before the table (from the name's prefix), kept here as the reference."""
    for prefixes, panel in ((("x_",), "position"), (("v_",), "velocity"), (("a_",), "acceleration"),
                            (("tau",), "actuator"), (("f_",), "force"), (("wave_",), "waves"),
                            (("E_", "H_", "energy"), "energy")):
        if name.startswith(prefixes):
            return panel
    return "other"


def reference_side(name: str) -> str:
    """The figures' master/slave rule before the table (from the name's tokens)."""
    tokens = name.split("_")
    if tokens[:2] == ["f", "h"] or "m" in tokens[1:]:
        return "m"
    if tokens[:2] == ["f", "e"] or "s" in tokens[1:]:
        return "s"
    return ""


def test_the_table_gives_what_the_name_rules_gave():
    """Same panels and sides as before for every signal, so recordings and figures are unchanged."""
    assert len(signals.SIGNALS) >= 40
    for name, row in signals.SIGNALS.items():
        assert row.name == name and row.unit in UNITS and row.panel in signals.PANELS and row.side in ("m", "s", "")
        assert (row.panel, row.side) == (reference_panel(name), reference_side(name)), name
        assert recording.entity_of(name) == f"plots/{row.panel}/{name}"


def test_the_recorder_and_the_figures_read_the_table(monkeypatch):
    assert tuple(recording.PANELS) == signals.PANELS
    assert recording.panel_of is signals.panel_of
    assert signals.panel_of("not_a_signal") == "other" and signals.side_of("not_a_signal") == ""
    # a row changed in the table changes the figure's style: the figures do look it up
    monkeypatch.setitem(signals.SIGNALS, "E_tlc", signals.Signal("E_tlc", "J", "energy", "s", "x", "y"))
    assert plotting._side("E_tlc") == plotting._side("x_s") != {}
    assert BASE_SIGNALS is signals.BASE_SIGNALS and MEASURED_SIGNALS is signals.MEASURED_SIGNALS


@pytest.mark.parametrize("name", sorted(couplings.registered()))
def test_every_signal_of_every_architecture_is_in_the_table(name: str):
    """A short run of each architecture with noisy sensors and a lossy channel (the most signals)."""
    entry = couplings.registered()[name]
    data = config.loading._resolve_extends(ROOT / "configs" / "fig05_four_channel_noise.yaml")
    data = config.loading._merge(data, {"architecture": {"type": name}})
    data = config.loading._merge(data, entry.example)
    data = config.loading._merge(data, {"sim": {"duration": 0.02}, "channel": {"loss": 0.1}})
    result = simulate(config.load_dict(data))
    missing = sorted(set(result.signals) - set(signals.SIGNALS))
    assert not missing, f"{name}: signals without a row in teleop_mj/core/signals.py: {missing}"
    assert set(MEASURED_SIGNALS) <= set(result.signals) and "channel_ms_age" in result.signals


def test_the_docs_list_is_the_table():
    """docs/signals.md holds the table as generated; every signal docs/contract.md names is a row of it."""
    text = (ROOT / "docs" / "signals.md").read_text()
    assert signals.markdown() in text, "docs/signals.md is stale: paste signals.markdown() into it"
    contract = (ROOT / "docs" / "contract.md").read_text()
    section = contract.split("## Signals", 1)[1].split("\n## ", 1)[0]
    assert "(signals.md)" in section
    named = {n for code in re.findall(r"`([^`]+)`", section) for n in re.split(r",\s*", code)}
    named = {n for n in named if re.fullmatch(r"[A-Za-z]\w*", n) and n not in ("trace",)}
    assert len(named) > 30 and named <= set(signals.SIGNALS), sorted(named - set(signals.SIGNALS))
    assert {"channel_ms_*", "channel_sm_*"} <= {n for code in re.findall(r"`([^`]+)`", section) for n in [code]}
