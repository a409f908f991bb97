"""sim.realtime: the run paced to wall-clock time, its deadline metrics, and the keys of a live device.

Timing assertions are one-sided or tolerant of a loaded machine: a paced loop can only be late, never early,
and how late depends on the load; the metrics must agree with the per-sample lateness they summarise.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core.loop import Simulation
from teleop_mj.core.realtime import Pacer, pacing_metrics, run_realtime
from teleop_mj.core.worlds import check_shared
from teleop_mj.errors import ConfigError
from conftest import experiment


def test_a_paced_run_is_the_unpaced_run_bit_for_bit_and_takes_its_wall_time():
    paced = experiment(sim={"duration": 0.4, "realtime": True})
    plain = experiment(sim={"duration": 0.4})
    t0 = time.perf_counter()
    r = run_realtime(Simulation(paced))
    wall = time.perf_counter() - t0
    ref = Simulation(plain).run()
    assert set(ref.signals) | {"rt_lateness"} == set(r.signals)
    for name, values in ref.signals.items():
        assert np.array_equal(values, r.signals[name]), name
    steps, dt = paced.sim.steps, paced.sim.dt
    lateness = r.signals["rt_lateness"]
    assert lateness.shape == (steps,) and np.all(lateness >= 0.0)  # never early
    # the last sample starts at its release (steps - 1) dt plus its lateness: the loop cannot be faster
    assert r.timing["loop_s"] >= (steps - 1) * dt + lateness[-1]
    assert wall >= (steps - 1) * dt
    assert r.metrics["us_per_step"] >= (steps - 1) / steps * dt * 1e6


def test_the_deadline_metrics_agree_with_the_lateness_of_each_sample():
    r = run_realtime(Simulation(experiment(sim={"duration": 0.3, "realtime": True})))
    lat, dt = r.signals["rt_lateness"], 1e-3
    m = r.metrics
    assert m["deadline_misses"] == int(np.count_nonzero(lat > dt))
    assert m["max_lateness_ms"] == pytest.approx(lat.max() * 1e3, rel=0, abs=0)
    assert m["jitter_p50_ms"] <= m["jitter_p90_ms"] <= m["jitter_p99_ms"] <= m["max_lateness_ms"]
    assert (m["deadline_misses"] > 0) == (m["max_lateness_ms"] > dt * 1e3)


def test_a_miss_is_a_start_after_the_next_release():
    dt = 1e-3
    lat = np.array([0.0, 0.5e-3, dt, np.nextafter(dt, 1.0), 3e-3])
    m = pacing_metrics(lat, dt)
    assert m["deadline_misses"] == 2  # exactly one period late is still within the sample's own period
    assert m["max_lateness_ms"] == 3.0
    assert m["jitter_p50_ms"] == pytest.approx(1.0)
    assert pacing_metrics(np.zeros(0), dt)["deadline_misses"] == 0


def test_the_pacer_never_wakes_early_and_catches_up_on_an_absolute_schedule():
    """The loop starts ``behind`` periods late. On the absolute schedule (release k = t0 + k dt) the overdue
    samples run back to back and the last one starts at its own release; a schedule re-anchored on each
    start would start it ``behind`` periods later. The margin between the two (0.2 s) leaves half of it to
    the load of the machine, so the test tells them apart without a timing race."""
    dt, behind, n = 2e-3, 100, 106
    p = Pacer(n, dt)
    p.t0 = time.perf_counter() - behind * dt
    starts = [p.wait(k) for k in range(n)]
    for k, s in enumerate(starts):
        assert s >= p.t0 + k * dt  # never before the release
    # behind schedule: the first samples run back to back, each as late as it is behind
    assert all(p.lateness[k] >= (behind - k) * dt for k in range(behind))
    # caught up: the last sample starts at its release (a re-anchored schedule: >= (n - 1 + behind) dt)
    assert starts[-1] - p.t0 < (n - 1) * dt + 0.5 * behind * dt


def test_a_udp_operator_needs_realtime_and_names_the_key():
    with pytest.raises(ConfigError, match=r"^operator\.type: udp needs sim\.realtime: true"):
        experiment(operator={"type": "udp"})
    exp = experiment(operator={"type": "udp"}, sim={"realtime": True})
    assert exp.operator.mode == "force" and exp.operator.peer is None


@pytest.mark.parametrize("key, value, message", [
    ("bind", "localhost", r"^operator\.bind: must be HOST:PORT"),
    ("bind", "127.0.0.1:70000", r"^operator\.bind: must be HOST:PORT"),
    ("peer", "127.0.0.1:0", r"^operator\.peer: the peer port must be 1\.\.65535"),
    ("timeout", 0, r"^operator\.timeout: "),
    ("mode", "position", r"^operator\.mode: "),
    ("stiffness", 100.0, r"^operator\.stiffness: only with mode: state"),
])
def test_bad_udp_keys_are_one_line_naming_the_key(key, value, message):
    with pytest.raises(ConfigError, match=message) as info:
        experiment(operator={"type": "udp", key: value}, sim={"realtime": True})
    assert "\n" not in str(info.value)


def test_paced_configs_never_run_unpaced():
    live = experiment(operator={"type": "udp"}, sim={"realtime": True})
    with pytest.raises(ConfigError, match=r"^operator\.type: udp is a live device"):
        Simulation(live).run()
    with pytest.raises(ConfigError, match=r"^sim\.realtime: "):
        Simulation(experiment(sim={"realtime": True})).run()
    with pytest.raises(ConfigError, match=r"^operator\.type: udp"):
        check_shared([live])
    # the resolved yaml keeps the keys (config.yaml of a live run loads again)
    again = config.load_dict(config.loading.yaml.safe_load(config.to_yaml(live)), name="again")
    assert again.operator == live.operator and again.sim.realtime


class _Interrupting:
    """An exchange that feeds a constant force and is interrupted (Ctrl-C) before sample ``at``."""

    def __init__(self, at: int) -> None:
        self.at, self.sent, self.finished = at, [], None

    def prepare(self, ref, base):
        self.ref = ref

    def start(self):
        pass

    def receive(self, k, now):
        if k == self.at:
            raise KeyboardInterrupt
        self.ref[0, k] = 1.0
        return None

    def send(self, k):
        self.sent.append(k)

    def finish(self, n, *, stopped):
        self.finished = (n, stopped)

    def signals(self, n):
        return {}

    def metrics(self, n):
        return {}


def test_an_interrupt_between_samples_ends_the_session_then_propagates():
    ex = _Interrupting(at=30)
    sim = Simulation(experiment(sim={"duration": 0.2, "realtime": True}, operator={"type": "force"}))
    with pytest.raises(KeyboardInterrupt):
        run_realtime(sim, exchange=ex)
    assert ex.sent == list(range(30)) and ex.finished == (30, False)


@pytest.mark.parametrize("key, value", [("bind", "256.1.1.1:47100"), ("peer", "no-such-host.invalid:47101")])
def test_an_unresolvable_address_is_refused_when_the_config_is_loaded(tmp_path, capsys, key, value):
    """``validate`` and ``run`` refuse it alike, one line naming the key, before a socket or a Simulation
    exists (the run directory is never made)."""
    from teleop_mj.cli import main
    from conftest import CONFIGS

    sets = ["architecture.type=pp", "sim.realtime=true", "operator.type=udp", "operator.start_timeout=0.2",
            f"operator.{key}={value}"]
    with pytest.raises(ConfigError, match=rf"^operator\.{key}: cannot resolve ") as info:
        config.load(CONFIGS / "base" / "seed.yaml", sets)
    assert "\n" not in str(info.value)
    args = [a for s in sets for a in ("--set", s)]
    assert main(["validate", str(CONFIGS / "base" / "seed.yaml"), *args]) == 2
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "base" / "seed.yaml"), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith(f"teleop-mj: error: operator.{key}: cannot resolve") for line in err)
    assert not out.exists()


class _Stalling(_Interrupting):
    """An exchange whose input of sample ``at`` takes ``stall`` s (a device driver that blocks)."""

    def __init__(self, at: int, stall: float) -> None:
        super().__init__(at=-1)
        self.stall_at, self.stall = at, stall

    def receive(self, k, now):
        if k == self.stall_at:
            time.sleep(self.stall)
        return super().receive(k, now)


def test_a_stall_between_samples_is_counted_as_deadline_misses_and_caught_up():
    """A 10 ms stall inside sample 50's exchange: sample 51 starts at least 9 ms after its release, so it and
    the samples run back to back after it miss their deadline (lateness > dt), whatever the load (a loaded
    machine can only add misses, which the count then includes: it must equal the lateness table's)."""
    dt, stall = 1e-3, 10e-3
    ex = _Stalling(at=50, stall=stall)
    sim = Simulation(experiment(sim={"duration": 0.3, "realtime": True}, operator={"type": "force"}))
    r = run_realtime(sim, exchange=ex)
    lat = r.signals["rt_lateness"]
    assert lat[51] >= stall - dt  # released 1 ms after 50's start, started after the 10 ms stall
    # each later release is dt later and starts never go back: lat[51 + j] >= lat[51] - j dt > dt for j < 8
    assert np.all(lat[51:51 + 8] > dt)
    assert r.metrics["deadline_misses"] >= 8 and r.metrics["deadline_misses"] == int(np.count_nonzero(lat > dt))
    assert r.metrics["max_lateness_ms"] >= (stall - dt) * 1e3
    assert r.metrics["steps"] == sim.steps and r.reason == "completed"
