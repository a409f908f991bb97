"""Every registered coupling (``core.couplings.registered()``) against the public contract (docs/contract.md).

Each architecture runs briefly with its ``example`` overrides on the seed's contact scenario (the wall at
0.8 m is first reached at t = 1.48 s): the base signals and their shapes, the signals its sides and its
``derive`` declare, the contract's metrics, determinism (two runs bit for bit), and the latency rule
(``spec.min_delay``: a latency-1 coupling refuses ``channel.delay: 0``, naming the key). Whatever is
registered runs here: a new module in ``teleop_mj/core/couplings/`` is tested without naming it.
"""
from __future__ import annotations

import numpy as np
import pytest
from pydantic import BaseModel

from teleop_mj import config
from teleop_mj.config import Strict
from teleop_mj.config import registry as config_registry
from teleop_mj.core import couplings
from teleop_mj.core.couplings import registry as coupling_registry
from teleop_mj.core.couplings.spec import CouplingSpec, min_delay
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import BASE_SIGNALS, simulate
from conftest import CONFIGS

#: docs/contract.md, "Metrics": what every run reports.
CONTRACT_METRICS = {"contact_force_rmse", "position_rmse", "max_penetration", "contact_samples", "stable",
                    "stability", "stability_reason", "steps", "us_per_step"}
DURATION = 3.0  # s: the first contact (t = 1.48 s) and 1.5 s of it
NAMES = sorted(couplings.registered())


def _data(name: str, **sections) -> dict:
    """The seed's contact scenario for ``name`` with its example overrides, then ``sections``."""
    spec = couplings.spec_of(name)
    data = config.loading._resolve_extends(CONFIGS / "base" / "seed.yaml")
    data = config.loading._merge(data, {"architecture": {"type": name}, "sim": {"duration": DURATION}})
    data = config.loading._merge(data, spec.example)
    return config.loading._merge(data, sections)


def test_the_registry_holds_the_exemplar_and_is_what_the_config_sees():
    assert {"four_channel", "pp", "pf"} <= set(NAMES)
    models = config_registry.models()
    for name, spec in couplings.registered().items():
        assert models[name] is spec.config
        assert config_registry.min_delay(name) == min_delay(spec) == spec.latency


@pytest.fixture(scope="module", params=NAMES)
def runs(request):
    name = request.param
    exp = config.load_dict(_data(name), name=f"contract_{name}")
    return couplings.spec_of(name), exp, simulate(exp), simulate(exp)


def test_signals_of_the_contract_and_of_the_spec(runs):
    spec, exp, a, _ = runs
    n = a.metrics["steps"]
    assert a.reason == "completed" and n == exp.sim.steps, a.reason
    base = ("t", "x_ref") + BASE_SIGNALS
    declared = spec.master.signals + spec.slave.signals + spec.derived_signals
    for name in base + declared:
        assert name in a.signals, name
        sig = a.signals[name]
        assert sig.shape == (n,) and sig.dtype == np.float64, (name, sig.shape, sig.dtype)
        assert np.all(np.isfinite(sig)), name
    np.testing.assert_array_equal(a.signals["t"], np.arange(n) * exp.sim.dt)
    # Nothing beyond the contract, the spec and the channel's statistics.
    extra = set(a.signals) - set(base) - set(declared)
    assert all(s.startswith(("channel_ms_", "channel_sm_")) for s in extra), extra


def test_metrics_of_the_contract(runs):
    _, _, a, _ = runs
    assert CONTRACT_METRICS <= set(a.metrics), CONTRACT_METRICS - set(a.metrics)
    assert a.metrics["stable"] is (a.metrics["stability"] == "settled")
    # The scenario is a contact one: the slave touches the wall at 0.8 m, or (scattering PP, whose slave
    # settles short of it on this reference) stays out of it and records no contact.
    touched = a.signals["x_s"].max() > a.experiment.environment.position
    assert (a.metrics["contact_samples"] > 0) == touched
    assert a.metrics["contact_samples"] == int(np.count_nonzero(a.signals["f_e"] > 0))


def test_two_runs_are_bit_identical(runs):
    _, _, a, b = runs
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name]), name
    timing = {"us_per_step"}
    assert {k: v for k, v in a.metrics.items() if k not in timing} == {
        k: v for k, v in b.metrics.items() if k not in timing}


@pytest.mark.parametrize("name", NAMES)
def test_latency_sets_the_smallest_delay(name):
    spec = couplings.spec_of(name)
    least = min_delay(spec)
    config.load_dict(_data(name, channel={"delay": least}), name="least")  # accepted
    if least == 0:
        return
    with pytest.raises(ConfigError, match=r"^channel\.delay: "):
        config.load_dict(_data(name, channel={"delay": least - 1}), name="short")
    with pytest.raises(ConfigError, match=r"^channel\.delay_back: "):
        config.load_dict(_data(name, channel={"delay": least, "delay_back": least - 1}), name="short")


class _ProbeConfig(Strict):
    type: str = "contract_probe"


@pytest.fixture
def latency_one():
    """A throwaway latency-1 coupling (PP's laws), registered like any other and removed afterwards."""
    pp = couplings.spec_of("pp")
    spec = CouplingSpec(name="contract_probe", config=_ProbeConfig, summary="probe", master=pp.master,
                        slave=pp.slave, packet_ms=pp.packet_ms, packet_sm=pp.packet_sm,
                        params=lambda e: (np.zeros(7), np.zeros(7)), latency=1)
    couplings.register(spec)
    try:
        yield spec
    finally:
        coupling_registry._REGISTRY.pop(spec.name)
        config_registry._MODELS.pop(spec.name)
        config_registry._MIN_DELAY.pop(spec.name)


def test_a_latency_one_coupling_refuses_delay_zero(latency_one):
    """The rule comes from the spec alone (spec.min_delay, passed by register): the probe's config model
    says nothing about delays."""
    assert issubclass(_ProbeConfig, BaseModel) and not hasattr(_ProbeConfig, "min_delay")
    data = _data("pp", architecture={"type": "contract_probe"})
    with pytest.raises(ConfigError, match=r"^channel\.delay: contract_probe needs a delay of at least 1 "):
        config.load_dict(_data("pp", architecture={"type": "contract_probe"}, channel={"delay": 0}), name="p")
    with pytest.raises(ConfigError, match=r"^channel\.delay_back: "):
        config.load_dict(config.loading._merge(data, {"channel": {"delay": 3, "delay_back": 0}}), name="p")
    exp = config.load_dict(config.loading._merge(data, {"channel": {"delay": 1}}), name="p")
    assert exp.channel.delay == 1
