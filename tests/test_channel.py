"""Channel models: exact delay, seeded reproducibility, loss and delay statistics, receiver policies.

The channel is data (:class:`teleop_mj.core.channel.Line`: a constant delay, or a delivery schedule computed
before the run by :func:`teleop_mj.core.engine.network_schedule`) plus the engine's delivery
(``core.engine._deliver``). Both are checked against the independent packet-by-packet receiver of
``tests/channel_reference.py`` (the pre-engine NetworkLine semantics), on seeded random delays, losses and
reordering, and end to end through runs.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core.channel import constant_line, create, draws, gilbert_elliott, network_line
from teleop_mj.core.engine import CHANNEL_CONSTANT, CHANNEL_SCHEDULE, network_schedule
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import Simulation, simulate
from channel_reference import ReferenceLine, engine_deliveries, reference_deliveries
from conftest import experiment

N = 200_000


def _cfg(**channel) -> config.ChannelConfig:
    return config.ChannelConfig.model_validate(channel)


def _line(seed=1, steps=N, latency=0, policy="hold", **channel):
    cfg = _cfg(**channel)
    return create(cfg, direction="ms", delay=cfg.delay, latency=latency, steps=steps,
                  rng=np.random.default_rng(seed), policy=policy)


def _draws(seed=1, steps=N, latency=0, **channel):
    cfg = _cfg(**channel)
    return draws(cfg, delay=cfg.delay, latency=latency, steps=steps, rng=np.random.default_rng(seed))


def _fresh(line, k: int) -> list[int]:
    """Send samples of the fresh packets the schedule delivers at k."""
    return line.src[line.ptr[k]:line.ptr[k + 1]].tolist()


def _index_packets(steps: int) -> np.ndarray:
    """Packet = (its send sample,), so a delivery says which packet arrived."""
    return np.arange(steps, dtype=float)[:, None]


@pytest.mark.parametrize("n", [0, 1, 4, 10])
def test_constant_channel_is_a_plain_delay_line(n):
    line = constant_line(n)
    assert line.kind == CHANNEL_CONSTANT and line.ideal and line.ring_rows == n + 1 and line.age is None
    got = engine_deliveries(line, _index_packets(50), idle=[-1.0], summed=[0.0])[:, 0]
    np.testing.assert_array_equal(got, [-1.0] * n + list(range(50 - n)))
    ref = reference_deliveries(ReferenceLine(np.full(50, n), np.zeros(50), idle=[-1.0], summed=[False], hold=True),
                               _index_packets(50))
    np.testing.assert_array_equal(got, ref[:, 0])
    with pytest.raises(ValueError, match="delay"):
        constant_line(-1)


def test_seeded_channel_delivers_the_same_packets_twice_and_seed_matters():
    kw = dict(delay=3, loss=0.2, jitter={"type": "uniform", "max": 4}, reorder=True)
    a, b, c = _line(seed=5, steps=5000, **kw), _line(seed=5, steps=5000, **kw), _line(seed=6, steps=5000, **kw)
    assert a.kind == CHANNEL_SCHEDULE and not a.ideal
    for name in ("ptr", "src", "lost", "age"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.lost, c.lost)


@pytest.mark.parametrize("p", [0.05, 0.3])
def test_independent_loss_rate_matches(p):
    line = _line(delay=2, loss=p, policy="zero")
    rate = line.lost.mean()
    assert abs(rate - p) < 4 * math.sqrt(p * (1 - p) / N)  # 4 sigma: a false alarm once in ~16000 runs
    # With a constant delay nothing is reordered: every sample whose packet was lost sees no fresh packet,
    # and every other sample exactly its own packet, sent 2 samples before.
    counts = np.diff(line.ptr)
    assert int((counts[2:] == 0).sum()) == int(line.lost[: N - 2].sum())
    assert set(counts.tolist()) <= {0, 1}
    np.testing.assert_array_equal(line.src, np.flatnonzero(~line.lost.astype(bool)[: N - 2]))


def test_gilbert_elliott_mean_loss_and_burstiness():
    b = config.BurstLossConfig(p_enter=0.02, p_exit=0.25, loss_good=0.01, loss_bad=0.9)
    lost = gilbert_elliott(np.random.default_rng(3), N, p_enter=b.p_enter, p_exit=b.p_exit,
                           loss_good=b.loss_good, loss_bad=b.loss_bad)
    assert lost.mean() == pytest.approx(b.mean_loss, rel=0.05)
    # Bursty: P(loss | previous lost) far above the mean (independent loss would give the mean).
    assert lost[1:][lost[:-1]].mean() > 3 * lost.mean()


def test_uniform_jitter_delay_distribution_with_reordering():
    d, jmax = 5, 6
    delays, lost = _draws(delay=d, jitter={"type": "uniform", "max": jmax})
    assert not lost.any()
    counts = np.bincount(delays - d, minlength=jmax + 1)
    expected = N / (jmax + 1)
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 22.46  # chi-square, 6 degrees of freedom, p = 0.001
    assert delays.min() == d and delays.max() == d + jmax
    line = _line(delay=d, jitter={"type": "uniform", "max": jmax}, reorder=True)
    assert line.delay == d + jmax and line.ring_rows == d + jmax + 1
    got = line.src[: line.ptr[20000]]
    assert np.all(np.diff(got) > 0)  # never an older packet after a newer one, never one twice
    assert len(got) < 20000 - d - jmax  # some packets were overtaken and dropped as stale
    # the packet in use is never fresher than the smallest delay, never older than a few samples
    assert line.age[d + jmax:].min() >= d


def test_fifo_line_never_drops_or_reorders():
    delays, _ = _draws(delay=2, jitter={"type": "uniform", "max": 8})
    line = _line(delay=2, jitter={"type": "uniform", "max": 8}, reorder=False)
    arrive = np.maximum.accumulate(np.arange(N) + delays)  # FIFO: a packet waits for its predecessor
    # every packet that arrives within the run is delivered once, in send order, at its FIFO arrival
    due = np.flatnonzero(arrive < N)
    np.testing.assert_array_equal(line.src, due)
    k = np.repeat(np.arange(N), np.diff(line.ptr))
    np.testing.assert_array_equal(k, arrive[due])


def test_receiver_policies_hold_and_zero():
    lost = np.zeros(10, dtype=bool)
    lost[[3, 4]] = True
    packets = np.column_stack([np.arange(10.0), np.full(10, 0.5)])  # (index, an energy increment)
    hold = network_line(np.zeros(10, dtype=int), lost, reorder=False, hold=True)
    zero = network_line(np.zeros(10, dtype=int), lost, reorder=False, hold=False)
    got_hold = engine_deliveries(hold, packets, idle=[-1.0, 0.0], summed=[0.0, 1.0])
    got_zero = engine_deliveries(zero, packets, idle=[-1.0, 0.0], summed=[0.0, 1.0])
    # hold: the last packet again, its increment zeroed (never counted twice); zero: the idle packet
    np.testing.assert_array_equal(got_hold[:6], [[0, .5], [1, .5], [2, .5], [2, 0], [2, 0], [5, .5]])
    np.testing.assert_array_equal(got_zero[:6], [[0, .5], [1, .5], [2, .5], [-1, 0], [-1, 0], [5, .5]])
    np.testing.assert_array_equal(hold.age[:6], [0, 0, 0, 1, 2, 0])


def test_hold_before_any_arrival_delivers_the_idle_packet():
    line = network_line(np.full(6, 3), np.zeros(6, dtype=bool), reorder=True, hold=True)
    got = engine_deliveries(line, _index_packets(6), idle=[-7.0], summed=[0.0])[:, 0]
    np.testing.assert_array_equal(got, [-7, -7, -7, 0, 1, 2])
    np.testing.assert_array_equal(line.age, [-1, -1, -1, 3, 3, 3])


def test_packets_arriving_together_are_merged():
    delays = np.array([3, 2, 1, 0])  # all four arrive at sample 3
    line = network_line(delays, np.zeros(4, dtype=bool), reorder=True, hold=False)
    assert _fresh(line, 3) == [0, 1, 2, 3]
    packets = np.column_stack([np.arange(10.0, 14.0), np.array([1.0, 2.0, 4.0, 8.0])])
    got = engine_deliveries(line, packets, idle=[0.0, 0.0], summed=[0.0, 1.0])
    # the newest packet's ordinary fields, the sum of the increments
    np.testing.assert_array_equal(got, [[0, 0], [0, 0], [0, 0], [13, 15]])


def test_network_schedule_drops_stale_and_lost_packets():
    # sent at 0..4: packet 1 overtakes packet 0 (stale on arrival), packet 3 is lost, packet 4 arrives past the run
    ptr, src, age = network_schedule(np.array([3, 1, 1, 0, 9]), np.array([0, 0, 0, 1, 0], dtype=bool))
    assert [src[ptr[k]:ptr[k + 1]].tolist() for k in range(5)] == [[], [], [1], [2], []]
    np.testing.assert_array_equal(age, [-1, -1, 1, 1, 2])


@pytest.mark.parametrize("seed", [11, 12, 13])
@pytest.mark.parametrize("hold", [True, False])
@pytest.mark.parametrize("reorder", [True, False])
def test_delivery_matches_the_reference_receiver_on_random_lines(seed, hold, reorder):
    """Seeded random delays (0..9 samples), losses (20 %) and packets with one summed field: the engine's
    delivery over the precomputed schedule equals the packet-by-packet reference, bit for bit, and so
    does the age of the packet in use."""
    rng = np.random.default_rng(seed)
    steps = 3000
    delays = rng.integers(0, 10, steps)
    lost = rng.random(steps) < 0.2
    packets = rng.normal(size=(steps, 3))
    summed = [0.0, 1.0, 0.0]
    idle = [0.25, 0.0, -0.5]
    line = network_line(delays, lost, reorder=reorder, hold=hold)
    ref_line = ReferenceLine(delays, lost, idle=idle, summed=[bool(x) for x in summed], hold=hold, reorder=reorder)
    ref = reference_deliveries(ref_line, packets)
    got = engine_deliveries(line, packets, idle=idle, summed=summed)
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(line.age, ref_line.age)
    # the scenario exercises every case: merges, stale drops, samples without a fresh packet
    counts = np.diff(line.ptr)
    assert (counts == 0).any() and (reorder is False or (counts > 1).any())
    assert len(line.src) < steps - lost.sum()


def test_delay_trace_file(tmp_path):
    f = tmp_path / "delays.txt"
    f.write_text("# delay per packet [samples]\n2\n2\n5\n1\n")
    (tmp_path / "exp.yaml").write_text(
        "architecture: pp\nsim: {duration: 0.01}\nchannel: {jitter: {type: trace, file: delays.txt}, reorder: true}\n")
    exp = config.load(tmp_path / "exp.yaml")  # the file path is relative to the config
    delays, _ = draws(exp.channel, delay=0, latency=0, steps=10, rng=np.random.default_rng(0))
    assert delays.tolist() == [2, 2, 5, 1, 1, 1, 1, 1, 1, 1]
    line = create(exp.channel, direction="ms", delay=0, latency=0, steps=10, rng=np.random.default_rng(0))
    # packet 2 (delay 5) is overtaken by 3 and 4 (delay 1): stale when it arrives at 7
    assert [_fresh(line, k) for k in range(10)] == [[], [], [0], [1], [3], [4], [5], [6], [7], [8]]
    with pytest.raises(ConfigError, match="^channel.jitter.file: delays must be >= 2"):
        create(exp.channel, direction="ms", delay=0, latency=2, steps=10, rng=np.random.default_rng(0))
    f.write_text("2\nfast\n")
    with pytest.raises(ConfigError, match="line 2"):
        create(exp.channel, direction="ms", delay=0, latency=0, steps=10, rng=np.random.default_rng(0))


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


@pytest.mark.parametrize("on_loss", ["hold", "zero"])
def test_a_run_over_a_lossy_line_uses_what_the_reference_receiver_delivers(on_loss):
    """End to end: PP's slave law, tau_s = B_s (v_m - v_s) + K_s (x_m - x_s) with the master's packet as
    the reference receiver delivers it from the recorded trace and the line's own seeded draws (the ms
    line's generator is stream 4 of sim.seed's SeedSequence), holds sample by sample; and the master's
    law likewise over the sm line (stream 5). Ideal sensors: a packet's x and v are the recorded ones."""
    ch = {"delay": 3, "delay_back": 5, "loss": 0.3, "jitter": {"type": "uniform", "max": 4}, "reorder": True,
          "on_loss": on_loss}
    exp = experiment(architecture={"type": "pp"}, channel=ch, sim={"duration": 1.0, "seed": 21})
    sim = Simulation(exp)
    s = sim.run().signals
    seeds = np.random.SeedSequence(exp.sim.seed).spawn(6)
    d_ms, d_sm = exp.channel.delays
    steps = exp.sim.steps
    sent = {"ms": np.column_stack([s["x_m"], s["v_m"]]), "sm": np.column_stack([s["x_s"], s["v_s"]])}
    got = {}
    for tag, delay, stream in (("ms", d_ms, 4), ("sm", d_sm, 5)):
        delays, lost = draws(exp.channel, delay=delay, latency=0, steps=steps,
                             rng=np.random.default_rng(seeds[stream]))
        ref = ReferenceLine(delays, lost, idle=[0.0] * 2, summed=[False] * 2, hold=on_loss == "hold")
        got[tag] = reference_deliveries(ref, sent[tag])
        np.testing.assert_array_equal(s[f"channel_{tag}_age"], ref.age)
    rx = got["ms"]
    np.testing.assert_allclose(s["tau_s"], 64.0 * (rx[:, 1] - s["v_s"]) + 40.0 * (rx[:, 0] - s["x_s"]),
                               rtol=0, atol=1e-12)
    rx = got["sm"]
    np.testing.assert_allclose(s["tau_m"], 16.0 * (rx[:, 1] - s["v_m"]) + 10.0 * (rx[:, 0] - s["x_m"]),
                               rtol=0, atol=1e-12)
    assert sim.ch_ms.lost.any() and sim.ch_sm.lost.any() and (np.diff(sim.ch_ms.ptr) == 0).any()


def test_asymmetric_constant_delays():
    exp = experiment(architecture={"type": "pp"}, channel={"delay": 3, "delay_back": 9}, sim={"duration": 1.0})
    s = simulate(exp).signals
    shift = lambda x, n: np.concatenate([np.zeros(n), x[: len(x) - n]])  # noqa: E731
    np.testing.assert_allclose(s["tau_m"], 16.0 * (shift(s["v_s"], 9) - s["v_m"]) + 10.0 * (shift(s["x_s"], 9) - s["x_m"]),
                               atol=1e-12)
    np.testing.assert_allclose(s["tau_s"], 64.0 * (shift(s["v_m"], 3) - s["v_s"]) + 40.0 * (shift(s["x_m"], 3) - s["x_s"]),
                               atol=1e-12)
