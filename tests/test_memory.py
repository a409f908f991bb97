"""Long runs in bounded memory: a run needs little more than its final arrays (8 bytes per sample and signal).

The engine writes every signal of sample k straight into column k of its final (signals, steps) tables, in
blocks of CHUNK samples (Python runs once per block: the ``on_block`` hook, the progress). The memory is
measured with tracemalloc (numpy reports its buffers to it), as the growth of the peak between a short and
a long run divided by the extra samples: the fixed part (model, imports) cancels. The reference it is
compared with is computed independently, from the arrays the run returned.
"""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from teleop_mj.core import resources
from teleop_mj.cli import main
from teleop_mj.errors import ConfigError
from teleop_mj.core.loop import BASE_SIGNALS, CHUNK, Simulation, simulate
from conftest import CONFIGS, experiment


def _peak(exp) -> tuple[int, int, int]:
    """(samples, tracemalloc peak of construction + run [B], bytes of the returned arrays)."""
    tracemalloc.start()
    try:
        result = Simulation(exp).run()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return result.metrics["steps"], peak, sum(a.nbytes for a in result.signals.values())


def _per_sample(short: float, long: float, **sections) -> tuple[float, float, float]:
    """(peak growth per extra sample, final arrays per sample, peak per sample of the long run) [B]."""
    _peak(experiment(sim={"duration": 0.05}, **sections))  # warm-up: lazy imports, caches
    n1, p1, _ = _peak(experiment(sim={"duration": short}, **sections))
    n2, p2, final = _peak(experiment(sim={"duration": long}, **sections))
    return (p2 - p1) / (n2 - n1), final / n2, p2 / n2


@pytest.mark.slow
def test_a_long_run_needs_little_more_than_its_final_arrays():
    """Four-channel, pid operator: t, the 8 base signals and x_ref are 80 B/sample. The peak grows by at most
    110 B per sample (measured ~107 with the engine: the arrays, the metrics' temporaries and the stability
    classifier's windows and input tail at the end; the list of per-sample tuples of the first loop took
    ~584), and a 60 s run peaks under 130 B per sample in all."""
    slope, final, total = _per_sample(10.0, 60.0)
    assert final == 80.0
    assert slope <= 1.375 * final, f"{slope:.1f} B/sample"
    assert total <= 130.0, f"{total:.1f} B/sample"


@pytest.mark.slow
def test_coupling_measured_and_channel_signals_are_bounded_too():
    """A coupling with signals (tests/echo_coupling.py: 3) and noisy sensors over a lossy, jittery line: the
    coupling's signals, the 8 measured ones and the channels' ages add 8 B/sample each; the growth stays
    within 60 % of the final arrays (measured +49 %, 274 B/sample against 184: the inputs drawn before the
    run, both lines' schedules and loss flags, 34 B/sample, and the sensors' noise tables, 32; and the
    metrics' temporaries, 24)."""
    from echo_coupling import echo_spec, run_with

    sections = dict(sensors={"master": {"position_noise": 1e-4}, "slave": {"force_noise": 0.05}},
                    channel={"delay": 10, "loss": 0.1, "jitter": {"type": "uniform", "max": 3}})
    echo = echo_spec()

    def peak(duration):
        tracemalloc.start()
        try:
            r = run_with(Simulation(experiment(sim={"duration": duration}, **sections)), echo)
            return r.metrics["steps"], tracemalloc.get_traced_memory()[1], sum(a.nbytes for a in r.signals.values())
        finally:
            tracemalloc.stop()

    peak(0.05)  # warm-up
    (n1, p1, _), (n2, p2, final) = peak(5.0), peak(15.0)
    final /= n2
    slope = (p2 - p1) / (n2 - n1)
    assert final == 8 * (9 + 1 + 8 + 3 + 2)  # t + base, x_ref, measured, coupling, two ages
    assert slope <= 1.6 * final, f"{slope:.1f} B/sample against {final:.1f} B/sample of arrays"


def test_trace_bytes_counts_the_returned_arrays():
    from echo_coupling import echo_spec, run_with

    for sections in ({}, {"architecture": {"type": "pf"}, "channel": {"delay": 5, "loss": 0.1},
                          "sensors": {"master": {"position_noise": 1e-4}}},
                     {"operator": {"type": "force", "profile": {"type": "constant", "value": 1.0}}}):
        exp = experiment(sim={"duration": 0.3}, **sections)
        s = Simulation(exp)
        expected = s.trace_bytes()
        assert sum(a.nbytes for a in s.run().signals.values()) == expected
    s = Simulation(experiment(sim={"duration": 0.3}))
    s.estimate = resources.estimate(s.experiment, coupling=echo_spec())
    assert sum(a.nbytes for a in run_with(s, echo_spec()).signals.values()) == s.trace_bytes()


def test_signals_are_contiguous_float64_rows_of_the_final_tables():
    r = simulate(experiment(sim={"duration": 0.5}))
    for name in ("x_m", "tau_s", "x_ref", "t"):
        a = r.signals[name]
        assert a.dtype == np.float64 and a.flags.c_contiguous and a.shape == (500,)


@pytest.mark.parametrize("block_steps", [1, 1000, 3 * CHUNK])
def test_block_boundaries_do_not_change_a_bit(block_steps):
    """Another block structure (the engine returns every sample, every 1000, or every 3 chunks) over a run
    that spans several chunks and does not end on a boundary: every signal identical to the plain run's.
    Noisy sensors and estimators (measured table, estimator state across blocks), the four-channel's
    accelerations and a lossy jittery line (its schedule and ages) included. What ``on_block`` sees of
    rows k0 .. k1-1 is final when it sees it."""
    exp = experiment(sim={"duration": (2 * CHUNK + 1234) / 1000},
                     sensors={"master": {"position_noise": 1e-4, "estimator": {"type": "kf"}},
                              "slave": {"force_noise": 0.05, "estimator": {"type": "difference", "cutoff_hz": 30}}},
                     channel={"delay": 7, "loss": 0.2, "jitter": {"type": "uniform", "max": 2}})
    plain = simulate(exp)
    seen: list[tuple[int, int]] = []
    copies: list[np.ndarray] = []

    def hook(k0, k1, rows):
        seen.append((k0, k1))
        copies.append(rows[k0:k1].copy())

    hooked = Simulation(exp).run(on_block=hook, block_steps=block_steps)
    n = 2 * CHUNK + 1234
    assert seen[-1][1] == n and [k1 for _, k1 in seen] == sorted({*range(block_steps, n, block_steps), n})
    assert [k0 for k0, _ in seen] == [0] + [k1 for _, k1 in seen[:-1]]
    # t, 8 base, x_ref, 8 measured, 2 ages
    assert plain.signals.keys() == hooked.signals.keys() and len(plain.signals) == 20
    for key in plain.signals:
        np.testing.assert_array_equal(plain.signals[key], hooked.signals[key], err_msg=key)
    table = np.column_stack([plain.signals[name] for name in BASE_SIGNALS])
    np.testing.assert_array_equal(np.concatenate(copies), table)


def test_a_coupling_s_signals_are_rows_of_its_final_table_past_the_first_block():
    """A coupling's signals (tests/echo_coupling.py) are written at every sample into one (n_sig, steps)
    table per side, whose rows the result returns without a copy: right past the first block."""
    from echo_coupling import echo_spec, run_with

    n = CHUNK + 777
    r = run_with(Simulation(experiment(sim={"duration": n / 1000})), echo_spec())
    assert r.metrics["steps"] == n
    np.testing.assert_array_equal(r.signals["tau_m_echo"], r.signals["tau_m"])
    np.testing.assert_array_equal(r.signals["tau_s_echo"], r.signals["tau_s"])
    np.testing.assert_array_equal(r.signals["k_echo"], np.arange(n, dtype=float))
    assert r.signals["tau_m_echo"].base is r.signals["k_echo"].base  # one master table, no copies
    assert r.signals["tau_m_echo"].base.shape == (1, 2, n)


def test_divergence_mid_chunk_keeps_every_recorded_sample():
    """A run that leaves its bounds after the first chunk: the partial chunk is in the trace, and it equals
    the same samples of a run that stops just before (the loop is causal)."""
    def pf_stiff_wall(duration: float):  # contact at 5.5 s (the reference starts at 4 s), then divergence
        return experiment(architecture={"type": "pf"}, environment={"stiffness": 1e5},
                          sim={"duration": duration, "force_bound": 150}, operator={"reference": {"start": 4.0}})

    exp = pf_stiff_wall(10.0)
    r = simulate(exp)
    n = r.metrics["steps"]
    assert not r.stable and CHUNK < n < exp.sim.steps and n % CHUNK
    # the stop row: the trace ends with the sample that left its bounds, every earlier one inside
    tau = np.maximum(np.abs(r.signals["tau_m"]), np.abs(r.signals["tau_s"]))
    assert tau[-1] >= 150 and np.all(tau[:-1] < 150)
    assert f"(sample {n - 1})" in r.reason and "sim.force_bound" in r.reason
    short = simulate(pf_stiff_wall((n - 1) / 1000))
    assert short.stable and short.metrics["steps"] == n - 1
    for key in ("x_m", "x_s", "f_e", "tau_m"):
        np.testing.assert_array_equal(r.signals[key][: n - 1], short.signals[key], err_msg=key)
    assert np.isfinite(r.signals["x_m"][: n - 1]).all()


def test_a_trace_that_cannot_fit_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    """Bad input, not a MemoryError minutes in: exit 2, one line naming sim.duration, nothing written."""
    monkeypatch.setattr(resources, "available_memory", lambda: 10 * 2**20)  # 10 MiB
    Simulation(experiment(sim={"duration": 20.0}))  # 20 000 samples: ~2.7 MiB estimated (run_bytes), fits
    with pytest.raises(ConfigError, match="sim.duration"):
        Simulation(experiment(sim={"duration": 200.0}))  # ~23 MiB: does not
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "fig03_four_channel_contact_sine.yaml"), "--set", "sim.duration=200",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sim.duration" in err[0] and "GiB" in err[0]
    assert not out.exists()


def test_a_recording_written_in_blocks_reads_back_whole(tmp_path, monkeypatch):
    """write_rrd sends a long trace in blocks (here of 1000 samples): every value, at its time, read back."""
    from teleop_mj.output import recording
    from test_cli import _scalars

    monkeypatch.setattr(recording, "SEND_BLOCK", 1000)
    r = simulate(experiment(sim={"duration": 2.5}))
    path = recording.write_rrd(tmp_path / "r.rrd", r.signals, config_yaml="a: 1", metrics={}, name="blocks")
    logged = _scalars(path)
    for sig in ("x_m", "f_e", "tau_s", "x_ref"):
        np.testing.assert_array_equal(logged["/" + recording.entity_of(sig)], r.signals[sig], err_msg=sig)


_RRD_RSS = """
import resource, sys
import numpy as np
import rerun  # imported before the measure: the SDK alone takes ~100 MB
from teleop_mj.output.recording import write_rrd
n = int(sys.argv[2])
signals = {"t": np.arange(n) * 1e-3}
signals.update({name: np.random.default_rng(0).random(n) for name in
                ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s", "x_ref")})
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
write_rrd(sys.argv[1], signals, config_yaml="a: 1", metrics={}, name="rss")
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024)
"""


@pytest.mark.slow
def test_writing_a_long_recording_needs_bounded_memory(tmp_path):
    """The peak RSS added by writing 1.2 M samples of 9 signals stays under 60 MB (sending each signal whole
    added ~385 B/sample, 460 MB here; in blocks it is ~25 MB whatever the length)."""
    import os
    import subprocess
    import sys

    from conftest import ROOT

    proc = subprocess.run([sys.executable, "-c", _RRD_RSS, str(tmp_path / "big.rrd"), "1200000"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    added = int(proc.stdout.strip().splitlines()[-1])
    assert added < 60e6, f"{added / 1e6:.0f} MB"
