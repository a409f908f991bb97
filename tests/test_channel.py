"""Channel models: exact delay, seeded reproducibility, loss and delay statistics, receiver policies."""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core.channel import DelayLine, NetworkLine, create, gilbert_elliott
from teleop_mj.errors import ConfigError
from teleop_mj.sim import simulate
from conftest import experiment

N = 200_000


def _cfg(**channel) -> config.ChannelConfig:
    return config.ChannelConfig.model_validate(channel)


def _line(seed=1, steps=N, latency=0, policy="hold", **channel):
    cfg = _cfg(**channel)
    return create(cfg, direction="ms", delay=cfg.delay, latency=latency, idle=None, steps=steps,
                  rng=np.random.default_rng(seed), policy=policy)


def _deliveries(line, steps=N):
    """Packet = its send index; returns what the receiver got at each sample (None: idle)."""
    return [line.transfer(k, k) for k in range(steps)]


def test_constant_channel_is_a_plain_delay_line():
    line = _line(delay=4)
    assert isinstance(line, DelayLine)
    assert _deliveries(line, 10) == [None] * 4 + list(range(6))


def test_seeded_channel_delivers_the_same_packets_twice_and_seed_matters():
    kw = dict(delay=3, loss=0.2, jitter={"type": "uniform", "max": 4}, reorder=True)
    a, b = _deliveries(_line(seed=5, **kw), 5000), _deliveries(_line(seed=5, **kw), 5000)
    assert a == b
    assert a != _deliveries(_line(seed=6, **kw), 5000)


@pytest.mark.parametrize("p", [0.05, 0.3])
def test_independent_loss_rate_matches(p):
    line = _line(delay=2, loss=p, policy="zero")
    got = _deliveries(line)
    rate = line.lost.mean()
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / N)  # 4 sigma: a false alarm once in ~16000 runs
    # With a constant delay nothing is reordered: every sample whose packet was lost sees the idle packet.
    idle = sum(x is None for x in got[2:])
    assert idle == int(line.lost[: N - 2].sum())


def test_gilbert_elliott_mean_loss_and_burstiness():
    b = config.BurstLossConfig(p_enter=0.02, p_exit=0.25, loss_good=0.01, loss_bad=0.9)
    lost = gilbert_elliott(np.random.default_rng(3), N, p_enter=b.p_enter, p_exit=b.p_exit,
                           loss_good=b.loss_good, loss_bad=b.loss_bad)
    assert lost.mean() == pytest.approx(b.mean_loss, rel=0.05)
    # Bursty: P(loss | previous lost) far above the mean (independent loss would give the mean).
    assert lost[1:][lost[:-1]].mean() > 3 * lost.mean()


def test_uniform_jitter_delay_distribution_with_reordering():
    d, jmax = 5, 6
    line = _line(delay=d, jitter={"type": "uniform", "max": jmax}, reorder=True)
    counts = np.bincount(line.delays - d, minlength=jmax + 1)
    expected = N / (jmax + 1)
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 22.46  # chi-square, 6 degrees of freedom, p = 0.001
    assert line.delays.min() == d and line.delays.max() == d + jmax
    got = [x for x in _deliveries(line, 20000) if x is not None]
    assert any(b < a for a, b in zip(got, got[1:])) is False  # never an older packet after a newer one
    assert len(set(got)) < 20000 - d - jmax  # some packets were overtaken and dropped as stale


def test_fifo_line_never_drops_or_reorders():
    line = _line(delay=2, jitter={"type": "uniform", "max": 8}, reorder=False)
    assert np.all(np.diff(np.arange(N) + line.delays) >= 0)
    got = [x for x in _deliveries(line, 20000)]
    fresh = [x for i, x in enumerate(got) if x is not None and (i == 0 or x != got[i - 1])]
    assert fresh == sorted(fresh) and len(set(fresh)) == len(fresh)


def test_receiver_policies_hold_and_zero():
    lost = np.zeros(10, dtype=bool)
    lost[[3, 4]] = True
    kw = dict(idle="idle", reorder=False)
    hold = NetworkLine(np.zeros(10, dtype=int), lost, policy="hold", held=lambda p: ("held", p), **kw)
    zero = NetworkLine(np.zeros(10, dtype=int), lost, policy="zero", **kw)
    assert [hold.transfer(k, k) for k in range(6)] == [0, 1, 2, ("held", 2), ("held", ("held", 2)), 5]
    assert [zero.transfer(k, k) for k in range(6)] == [0, 1, 2, "idle", "idle", 5]


def test_packets_arriving_together_are_combined():
    delays = np.array([3, 2, 1, 0])  # all four arrive at sample 3
    line = NetworkLine(delays, np.zeros(4, dtype=bool), idle=0, reorder=True, policy="zero",
                       combine=lambda ps: ("sum", sum(ps)))
    assert [line.transfer(k, k + 10) for k in range(4)] == [0, 0, 0, ("sum", 10 + 11 + 12 + 13)]


def test_delay_trace_file(tmp_path):
    f = tmp_path / "delays.txt"
    f.write_text("# delay per packet [samples]\n2\n2\n5\n1\n")
    (tmp_path / "exp.yaml").write_text(
        "architecture: pp\nsim: {duration: 0.01}\nchannel: {jitter: {type: trace, file: delays.txt}, reorder: true}\n")
    exp = config.load(tmp_path / "exp.yaml")  # the file path is relative to the config
    line = create(exp.channel, direction="ms", delay=0, latency=0, idle=None, steps=10,
                  rng=np.random.default_rng(0))
    assert line.delays.tolist() == [2, 2, 5, 1, 1, 1, 1, 1, 1, 1]
    f.write_text("2\nfast\n")
    with pytest.raises(ConfigError, match="line 2"):
        create(exp.channel, direction="ms", delay=0, latency=0, idle=None, steps=10, rng=np.random.default_rng(0))


def test_channel_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="^channel.loss"):
        config.load_dict({"architecture": "pp", "channel": {"loss": 1.5}})
    with pytest.raises(ConfigError, match="^channel.burst"):
        config.load_dict({"architecture": "pp", "channel": {"loss": 0.1, "burst": {}}})
    with pytest.raises(ConfigError, match="^channel.jitter.max"):
        config.load_dict({"architecture": "pp", "channel": {"jitter": {"type": "uniform"}}})
    with pytest.raises(ConfigError, match="^channel.delay_back"):
        config.load_dict({"architecture": "pp", "channel": {"delay_back": -2}})


def test_simulation_over_a_lossy_jittery_channel_is_reproducible_and_records_packet_age():
    ch = {"delay": 4, "loss": 0.2, "jitter": {"type": "uniform", "max": 3}, "reorder": True}
    a = simulate(experiment(architecture={"type": "pp"}, channel=ch, sim={"duration": 2.0}))
    b = simulate(experiment(architecture={"type": "pp"}, channel=ch, sim={"duration": 2.0}))
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name]), name
    age = a.signals["channel_ms_age"]
    assert age[100:].min() >= 4 and age.mean() > 4


def test_asymmetric_constant_delays():
    exp = experiment(architecture={"type": "pp"}, channel={"delay": 3, "delay_back": 9}, sim={"duration": 1.0})
    s = simulate(exp).signals
    shift = lambda x, n: np.concatenate([np.zeros(n), x[: len(x) - n]])  # noqa: E731
    np.testing.assert_allclose(s["tau_m"], 16.0 * (shift(s["v_s"], 9) - s["v_m"]) + 10.0 * (shift(s["x_s"], 9) - s["x_m"]),
                               atol=1e-12)
    np.testing.assert_allclose(s["tau_s"], 64.0 * (shift(s["v_m"], 3) - s["v_s"]) + 40.0 * (shift(s["x_m"], 3) - s["x_s"]),
                               atol=1e-12)
