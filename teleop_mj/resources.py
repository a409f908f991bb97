"""Memory and work of a run, estimated from its config before anything is allocated.

A run keeps its whole trace in memory (the loop stores one row per sample, the trace is collected into
arrays at the end, then written), so its memory grows with the number of samples; the channel's delay
lines grow with the delay. Both are known from the config alone, so a config that would need more memory
than the limit ``sim.max_memory_mb`` [MB] is refused with one line before the simulator allocates
anything (``sim.duration: 1e12``, ``channel.delay: 1000000000``), instead of failing in numpy or
swapping the machine for minutes. ``teleop-mj validate`` prints the estimate.

The model, in bytes (CPython 3.11, 64-bit), is an estimate of the process's peak resident memory: the
per-sample part is checked against ``tracemalloc`` peaks in ``tests/test_runtime.py`` (it must bound
the measured peak from above and stay within a small factor of it); measured resident memory of
``teleop-mj run`` with its recording, fig03 at 400 s (400 000 samples): 402 MB, estimate 429 MB::

    memory = SAFETY * (steps * per_sample + delay_line_bytes) + FIXED_BYTES
    per_sample = LOOP_BYTES_PER_SAMPLE                       the loop's row of the base signals
               + signals * TRACE_BYTES_PER_VALUE * 3         the collected arrays, one copy while
                                                             collecting / computing metrics, and the
                                                             recording's columns
               + extras * EXTRA_BYTES_PER_VALUE              coupling signals, kept as Python floats
               + MEASURED_BYTES_PER_SAMPLE (non-ideal sensors) + PROFILE_BYTES_PER_VALUE per profile
               + NETWORK_BYTES_PER_SAMPLE per non-ideal line (jitter, loss: per-packet schedule)
    delay_line_bytes = DELAY_LINE_BYTES_PER_SLOT * delay     per constant-delay line
                     | NETWORK_BYTES_PER_SLOT * (max delay + 1) per jittery / lossy line

``signals`` counts every recorded (n,) array: ``t``, the base signals, ``x_ref``, the measured signals,
the coupling's and the channel's. The per-sample constants describe how :mod:`teleop_mj.sim` stores the
trace today (Python tuples of floats); whoever changes that storage updates them here, in one place.

Work: ``steps`` samples at about :data:`US_PER_STEP` µs each (``teleop-mj bench``: 3.6 to 5 µs per step
in the loop, 5 to 8 with the recording), printed as a rough duration.
"""
from __future__ import annotations

from dataclasses import dataclass

from teleop_mj.errors import ConfigError

__all__ = [
    "Estimate",
    "estimate",
    "check",
    "DEFAULT_MAX_POINTS",
    "check_grid_size",
    "US_PER_STEP",
]

MB = 1 << 20
#: Default of ``teleop-mj sweep --max-points``: the largest grid a sweep expands.
DEFAULT_MAX_POINTS = 100_000

#: The loop's row per sample: a list slot (8) + a tuple of 8 (104) + 8 float objects (8 x 24).
LOOP_BYTES_PER_SAMPLE = 8 + 104 + 8 * 24
#: One value of a collected (n,) float64 array.
TRACE_BYTES_PER_VALUE = 8
#: A coupling signal in the loop: a preallocated list slot (8) and its float object (24).
EXTRA_BYTES_PER_VALUE = 8 + 24
#: The measured row of non-ideal sensors (like the loop's row) plus its (n, 8) table while collecting.
MEASURED_BYTES_PER_SAMPLE = LOOP_BYTES_PER_SAMPLE + 8 * 8
#: A precomputed profile value (reference, open-loop force, noise draws): list slot + float + its array.
PROFILE_BYTES_PER_VALUE = 8 + 24 + 8
#: A non-ideal line's schedule per packet: delays (int64, and the FIFO pass), loss flag, arrival list
#: (slot + int object), loss list, age list, and the random draws made for it.
NETWORK_BYTES_PER_SAMPLE = 8 * 3 + 1 + (8 + 32) + 8 + (8 + 32) + 16
#: A constant delay line: one list slot per sample of delay.
DELAY_LINE_BYTES_PER_SLOT = 8
#: A jittery/lossy line: one (empty) list per slot of its ring (8 + 56).
NETWORK_BYTES_PER_SLOT = 8 + 56
#: What a run costs whatever its length: the interpreter with numpy, MuJoCo and Rerun imported, the
#: compiled model (measured: ~150 MB resident for a 20 s run).
FIXED_BYTES = 160 * MB
#: Margin on the per-sample and delay-line terms (allocator rounding, the writers' buffers).
SAFETY = 1.15
#: Size of ``recording.rrd`` per byte of trace (fig03: 78.1 MB of recording for 32.0 MB of trace).
RRD_BYTES_PER_TRACE_BYTE = 2.6
#: Loop plus recording cost per sample, for the printed duration [µs].
US_PER_STEP = 8.0


@dataclass(frozen=True)
class Estimate:
    """What a run will cost.

    Attributes:
        steps: samples.
        signals: recorded per-sample signals (each an (steps,) float64 array in ``trace.npz``).
        trace_bytes: ``steps * signals * 8``, the collected trace [bytes].
        delay_line_bytes: both directions' delay lines [bytes].
        total_bytes: the peak estimate of the whole run [bytes].
        limit_bytes: ``sim.max_memory_mb`` [bytes].
        seconds: rough wall time of the loop and the recording [s].
        largest_delay: (config key, samples) of the longest delay line.
    """

    steps: int
    signals: int
    trace_bytes: int
    delay_line_bytes: int
    total_bytes: int
    limit_bytes: int
    seconds: float
    largest_delay: tuple[str, int]

    @property
    def total_mb(self) -> float:
        return self.total_bytes / MB

    def output_bytes(self, *, rrd: bool = True) -> int:
        """Estimated size of the run's files [bytes]: ``trace.npz`` (uncompressed) and ``recording.rrd``."""
        return int(self.trace_bytes * (1 + (RRD_BYTES_PER_TRACE_BYTE if rrd else 0))) + 64 * 1024

    def summary(self) -> str:
        """One line, e.g. ``memory ~21.3 MB (limit sim.max_memory_mb = 2048), 10000 steps x 10 signals, ~0.08 s``."""
        return (f"memory ~{_fmt_mb(self.total_bytes)} (limit sim.max_memory_mb = {self.limit_bytes / MB:g}), "
                f"{self.steps} steps x {self.signals} signals, ~{_fmt_s(self.seconds)}")


def _fmt_mb(n: float) -> str:
    mb = n / MB
    if mb < 100:
        return f"{mb:.3g} MB"
    return f"{mb:.0f} MB" if mb < 1e6 else f"{mb:.3g} MB ({n / (1 << 40):.3g} TiB)"


def _fmt_s(s: float) -> str:
    if s < 120:
        return f"{s:.2g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    return f"{s / 3600:.3g} h"


def _line_delays(experiment) -> list[tuple[str, int, bool]]:
    """(key, longest delay [samples], constant) of each direction's line, from the config alone."""
    ch = experiment.channel
    d_ms, d_sm = ch.delays
    keys = ("channel.delay", "channel.delay" if ch.delay_back is None else "channel.delay_back")
    if ch.ideal:
        return [(keys[0], d_ms, True), (keys[1], d_sm, True)]
    j = ch.jitter
    if j.type == "uniform":
        return [("channel.jitter.max" if j.max >= d else k, d + j.max, False) for k, d in zip(keys, (d_ms, d_sm))]
    if j.type == "trace":
        from teleop_mj.channel import read_delay_trace  # already read (and checked) by config.load

        longest = int(read_delay_trace(j.file).max())
        return [("channel.jitter.file", longest, False)] * 2
    return [(keys[0], d_ms, False), (keys[1], d_sm, False)]


def estimate(experiment, *, extra_signals: int | None = None) -> Estimate:
    """The memory and work of ``experiment`` (see the module docstring for the model).

    Args:
        experiment: a validated :class:`~teleop_mj.config.Experiment`.
        extra_signals: the coupling's signal count, if known; None builds the coupling to ask it (cheap:
            no buffer is allocated before ``allocate``).
    """
    e = experiment
    steps = e.sim.steps
    if extra_signals is None:
        from teleop_mj import architectures

        extra_signals = len(architectures.create(e).signal_names)
    lines = _line_delays(e)
    network = sum(not constant for _, _, constant in lines)
    ideal_sensors = e.sensors.master.ideal and e.sensors.slave.ideal
    pid = e.operator.type == "pid"
    signals = 1 + 8 + int(pid) + (0 if ideal_sensors else 8) + extra_signals + network  # t, base, x_ref, ...
    profiles = 1 + int(e.environment.type == "force") + sum(
        bool(s.position_noise) + bool(s.force_noise) for s in (e.sensors.master, e.sensors.slave))
    per_sample = (LOOP_BYTES_PER_SAMPLE + 3 * TRACE_BYTES_PER_VALUE * signals + EXTRA_BYTES_PER_VALUE * extra_signals
                  + (0 if ideal_sensors else MEASURED_BYTES_PER_SAMPLE) + PROFILE_BYTES_PER_VALUE * profiles
                  + NETWORK_BYTES_PER_SAMPLE * network)
    delay_bytes = sum((DELAY_LINE_BYTES_PER_SLOT * d) if constant else NETWORK_BYTES_PER_SLOT * (d + 1)
                      for _, d, constant in lines)
    key, longest, _ = max(lines, key=lambda item: item[1])
    return Estimate(
        steps=steps,
        signals=signals,
        trace_bytes=steps * signals * TRACE_BYTES_PER_VALUE,
        delay_line_bytes=delay_bytes,
        total_bytes=int(SAFETY * (steps * per_sample + delay_bytes)) + FIXED_BYTES,
        limit_bytes=int(e.sim.max_memory_mb * MB),
        seconds=steps * US_PER_STEP * 1e-6,
        largest_delay=(key, longest),
    )


def check(experiment, *, extra_signals: int | None = None) -> Estimate:
    """The estimate, or :class:`~teleop_mj.errors.ConfigError` when it exceeds ``sim.max_memory_mb``.

    The message names the key that makes the run large: the longest delay line when the delay lines
    outweigh the trace, else ``sim.duration`` (with ``sim.dt``).
    """
    est = estimate(experiment, extra_signals=extra_signals)
    if est.total_bytes <= est.limit_bytes:
        return est
    limit = f"over the limit sim.max_memory_mb = {est.limit_bytes / MB:g} (raise it to run anyway)"
    if est.delay_line_bytes > est.total_bytes - est.delay_line_bytes:
        key, samples = est.largest_delay
        raise ConfigError(f"{key}: a delay line of {samples} samples makes the run need ~{_fmt_mb(est.total_bytes)}, "
                          f"{limit}")
    sim = experiment.sim
    raise ConfigError(f"sim.duration: {sim.duration:g} s at sim.dt = {sim.dt:g} s is {est.steps:.4g} steps, "
                      f"~{_fmt_mb(est.total_bytes)}, {limit}")


def check_grid_size(n: int, *, limit: int, what: str) -> None:
    """Refuse a grid (or one range axis) of ``n`` points over ``limit`` (``--max-points``), before expanding it."""
    if n > limit:
        raise ConfigError(f"{what}: {n:.4g} points, over the limit --max-points = {limit} (raise it to run anyway)")
