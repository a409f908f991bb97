"""Memory and work of a run, estimated from its config before anything is allocated.

A run stores its trace in float64 tables allocated before the loop (:mod:`teleop_mj.core.loop`): the compiled
engine (:mod:`teleop_mj.core.engine`) writes every signal of sample k straight into column k of its final
(signals, steps) table, so a run's memory grows with its samples; the channel's ring buffers grow with the
delay. Both are known from the config alone, so a config that would need more memory than the limit
``sim.max_memory_mb`` [MB] is refused with one line before the simulator allocates anything
(``sim.duration: 1e12``, ``channel.delay: 1000000000``), instead of failing in numpy or swapping the machine
for minutes. The simulator also refuses a run whose own allocations exceed the memory the machine can give
it now (:func:`available_memory`). ``teleop-mj validate`` prints the estimate.

The model, in bytes, is an estimate of the process's peak resident memory. The variable part is checked
against ``tracemalloc`` peaks in ``tests/test_runtime.py`` (it must bound the measured peak from above and
stay within a factor of two of it). Measured growth of the peak between 10 and 30 s runs (engine): 107
B/sample for fig03 (model 104), 197 noisy sensors (model 200), 147 a jittery lossy line (model 154); a
delay line of 400 000 samples each way: 25.6 MB of ring buffers (model: the same). The estimate's variable
part (with :data:`SAFETY`) is 1.14 to 1.25 times the measured peak of these runs. The simulator's check
against :func:`available_memory` uses that variable part (:attr:`Estimate.run_bytes`): the fixed part is
already resident when it is built::

    memory = SAFETY * (steps * per_sample + RUN_BYTES + delay_line_bytes) + FIXED_BYTES
    per_sample = TRACE_BYTES_PER_VALUE * signals            the final tables' rows: t, base, x_ref,
                                                            measured, coupling (and derived), ages
               + PROFILE_BYTES_PER_VALUE * profiles          force profiles (float64 arrays)
               + NOISE_BYTES_PER_SAMPLE * noisy sides        a side's (2, steps) noise draws
               + NETWORK_BYTES_PER_SAMPLE * network lines    the delivery schedule (ptr, src) and loss flags
               + METRICS_BYTES_PER_SAMPLE                    the metrics' temporaries at the end
               + COUPLING_METRICS_BYTES_PER_SAMPLE           (a coupling with signals: its metrics')
    delay_line_bytes = per line: RING_BYTES_PER_VALUE * packet width * (longest delay + 1)

``signals`` counts every recorded (steps,) column of ``trace.npz`` (an (n, d) signal of MJCF devices is d
of them, the joint tables q and tau one per joint): ``t``, the base signals, ``x_ref``, the
measured signals, the coupling's own and derived signals and the channels' ``age``; ``trace_bytes`` (8
per sample and signal) is the size of the returned arrays and of ``trace.npz``. Resident memory (max
RSS) of ``teleop-mj run`` of fig03 with its recording, measured before the engine against the estimate of
the time: 212 / 261 MiB at 600 s, 502 / 535 MiB at 3000 s, 951 / 1105 MiB at 8000 s (8 M samples); the
recording's writer adds a bounded 80 to 145 MiB, which :data:`FIXED_BYTES` covers. The engine's own
temporaries outside numpy (the schedule's sort, in numba's allocator: ~24 B per sample and network line,
freed before the tables are allocated) are not in ``tracemalloc``'s view; the margin covers them.

Work: ``steps`` samples at about :data:`US_PER_STEP` µs each, printed as a rough duration.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from teleop_mj.config.task import task_axes
from teleop_mj.errors import ConfigError

__all__ = [
    "Estimate",
    "estimate",
    "check",
    "available_memory",
    "DEFAULT_MAX_POINTS",
    "check_grid_size",
    "US_PER_STEP",
]

MB = 1 << 20
GiB = 1 << 30
#: Default of ``teleop-mj sweep --max-points``: the largest grid a sweep expands.
DEFAULT_MAX_POINTS = 100_000

#: Samples per engine call: :data:`teleop_mj.core.loop.CHUNK` (not imported: this module loads no simulator).
CHUNK = 4096
#: One value of a final (steps,) float64 array (a row of a table, ``t``, ``x_ref``, a line's ``age``).
TRACE_BYTES_PER_VALUE = 8
#: A precomputed profile value (open-loop force, environment force): one float64.
PROFILE_BYTES_PER_VALUE = 8
#: A side's noise draws: a (2, steps) float64 table (position, force) whenever the side has any noise.
NOISE_BYTES_PER_SAMPLE = 2 * 8
#: A non-ideal line's delivery schedule: ``ptr`` (int64, steps + 1) and ``src`` (int64, at most one entry
#: per packet), and its loss flags (uint8).
NETWORK_BYTES_PER_SAMPLE = 8 + 8 + 1
#: The metrics' temporaries at the end of the run (x_m - x_s and its square, the contact mask; measured
#: 17 B/sample above the arrays for fig03 and scattering).
METRICS_BYTES_PER_SAMPLE = 24
#: A coupling's own metrics over its signals (TDPA's port check: 48 B/sample above the others, measured).
COUPLING_METRICS_BYTES_PER_SAMPLE = 48
#: A channel ring buffer: one float64 per packet value and slot (a line keeps its last ``delay + 1`` packets).
RING_BYTES_PER_VALUE = 8
#: What a run allocates whatever its length (MjData, the engine's small arrays, the estimators, the
#: coupling's state; ~100 KB measured).
RUN_BYTES = 128 << 10
#: What a run costs whatever its length, outside tracemalloc's view: the interpreter with numpy, MuJoCo and
#: Rerun imported, the compiled model and kernels (~73 MiB resident, ``--no-rrd``), and the recording's
#: writer (its buffers, bounded: 80 to 145 MiB measured for fig03 between 600 and 8000 s).
FIXED_BYTES = 192 * MB
#: Margin on the variable terms (allocator rounding, the writers' buffers, numba's own temporaries).
SAFETY = 1.15
#: Size of ``recording.rrd`` per byte of trace (fig03: 78.1 MB of recording for 32.0 MB of trace).
RRD_BYTES_PER_TRACE_BYTE = 2.6
#: Loop plus recording cost per sample, for the printed duration [µs].
US_PER_STEP = 8.0

#: Signals of the base table and of the measured table (:data:`teleop_mj.core.signals.BASE_SIGNALS`, ``MEASURED_SIGNALS``).
_TABLE_SIGNALS = 8


@dataclass(frozen=True)
class Estimate:
    """What a run will cost.

    Attributes:
        steps: samples.
        signals: recorded per-sample signals (each an (steps,) float64 array in ``trace.npz``).
        trace_bytes: ``steps * signals * 8``, the returned arrays (and ``trace.npz``) [bytes].
        delay_line_bytes: both directions' ring buffers of packets [bytes].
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

    @property
    def run_bytes(self) -> int:
        """What the run itself allocates, ``total_bytes - FIXED_BYTES`` [bytes] (the fixed part is the
        process's, already resident when the simulator is built)."""
        return self.total_bytes - FIXED_BYTES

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
        from teleop_mj.core.channel import read_delay_trace  # already read (and checked) by config.load

        longest = int(read_delay_trace(j.file).max())
        return [("channel.jitter.file", longest, False)] * 2
    return [(keys[0], d_ms, False), (keys[1], d_sm, False)]


def _operator_signals(op) -> int:
    """The operator's recorded signals: ``x_ref`` (pid, a replayed x_ref, the arm's intention point) and the
    arm's ``f_arm``, ``E_arm``, ``E_arm_out``, ``f_int``."""
    if op.type == "arm":
        return 5
    return int(op.type == "pid" or (op.type == "replay" and op.signal == "x_ref"))


def _signal_count(experiment, coupling) -> int:
    """Recorded (steps,) signals: ``t``, the 8 base signals, ``x_ref`` (pid operator), the 8 measured ones
    (non-ideal sensors), the coupling's own and derived signals, each non-ideal line's ``age``, and a paced
    run's ``rt_lateness`` with a live device's ``device_held`` (and ``x_dev``, ``v_dev`` in state mode)."""
    e = experiment
    ideal_sensors = e.sensors.master.ideal and e.sensors.slave.ideal
    network = 0 if e.channel.ideal else 2
    live = int(e.sim.realtime) + (0 if e.operator.type != "udp" else 1 + 2 * (e.operator.mode == "state"))
    d = task_axes(e)
    if d == 1 and e.master.model is None:  # the 1-DoF scene: one column per signal
        return (1 + _TABLE_SIGNALS + _operator_signals(e.operator) + (0 if ideal_sensors else _TABLE_SIGNALS)
                + len(coupling.signal_names) + len(coupling.derived_signals) + network + live)
    # MJCF devices: every task signal has d columns, and the joint table q_m, q_s, tau_m, tau_s (2 n_joints
    # columns per device) comes beside them; counted in (steps,) columns
    from teleop_mj.config.task import device_info

    joints = sum(len(device_info(dev.model, key=f"{side}.model").joints)
                 for side, dev in (("master", e.master), ("slave", e.slave)))
    sides = (coupling.master, coupling.slave)
    own = sum(len(s.signals) + (d - 1) * len(s.vector_signals) for s in sides)
    return (1 + d * (_TABLE_SIGNALS + _operator_signals(e.operator) + (0 if ideal_sensors else _TABLE_SIGNALS))
            + 2 * joints + own + len(coupling.derived_signals) + network + live)


def estimate(experiment, *, coupling=None) -> Estimate:
    """The memory and work of ``experiment`` (see the module docstring for the model).

    Args:
        experiment: a validated :class:`~teleop_mj.config.Experiment`.
        coupling: its :class:`~teleop_mj.core.couplings.CouplingSpec` (signals, packet sizes); None looks
            it up.
    """
    e = experiment
    steps = e.sim.steps
    if coupling is None:
        from teleop_mj.core.couplings import spec_of

        coupling = spec_of(e.architecture.type)
    lines = _line_delays(e)
    network = sum(not constant for _, _, constant in lines)
    signals = _signal_count(e, coupling)
    own = len(coupling.signal_names)
    env = e.environment
    profiles = (int(_operator_signals(e.operator) == 0)  # pid: x_ref is a signal (the arm's drive: its x_0 is);
                # udp: the received input (x_dev, v_dev in state mode are counted as signals, views of it)
                + int(env.type == "spring" or (env.type == "force" and env.profile is not None)))
    noisy = sum(bool(s.position_noise or s.force_noise) for s in (e.sensors.master, e.sensors.slave))
    per_sample = (TRACE_BYTES_PER_VALUE * signals + PROFILE_BYTES_PER_VALUE * profiles
                  + NOISE_BYTES_PER_SAMPLE * noisy + NETWORK_BYTES_PER_SAMPLE * network
                  + METRICS_BYTES_PER_SAMPLE + (COUPLING_METRICS_BYTES_PER_SAMPLE if own else 0))
    d = task_axes(e)
    widths = (coupling.packet_ms.size(d), coupling.packet_sm.size(d))  # values per packet, ms and sm
    # the engine's ring of each line keeps the packets of its last (longest delay + 1) samples
    delay_bytes = sum(RING_BYTES_PER_VALUE * width * (d + 1) for (_, d, _), width in zip(lines, widths))
    key, longest, _ = max(lines, key=lambda item: item[1])
    variable = steps * per_sample + RUN_BYTES + delay_bytes
    return Estimate(
        steps=steps,
        signals=signals,
        trace_bytes=steps * signals * TRACE_BYTES_PER_VALUE,
        delay_line_bytes=delay_bytes,
        total_bytes=int(SAFETY * variable) + FIXED_BYTES,
        limit_bytes=int(e.sim.max_memory_mb * MB),
        seconds=steps * e.sim.dt if e.sim.realtime else steps * US_PER_STEP * 1e-6,  # paced: its duration
        largest_delay=(key, longest),
    )


def check(experiment, *, coupling=None, physical: bool = False) -> Estimate:
    """The estimate, or :class:`~teleop_mj.errors.ConfigError` when the run cannot have its memory.

    Refused: an estimate over ``sim.max_memory_mb``; with ``physical`` (the simulator, about to allocate)
    also a run whose own part (:attr:`Estimate.run_bytes`) exceeds :func:`available_memory`. ``validate``
    and a sweep's plan apply the limit only: they allocate nothing, and the points may run elsewhere.
    Either message is one line naming the key that makes the run large: the longest delay line when the
    delay lines outweigh the rest, else ``sim.duration`` (with ``sim.dt``).
    """
    est = estimate(experiment, coupling=coupling)
    if est.total_bytes > est.limit_bytes:
        _refuse(experiment, est, f"~{_fmt_mb(est.total_bytes)}",
                f"over the limit sim.max_memory_mb = {est.limit_bytes / MB:g} (raise it to run anyway)")
    if physical:
        avail = available_memory()
        if avail is not None and est.run_bytes > avail:
            _refuse(experiment, est, f"~{est.run_bytes / GiB:.3g} GiB",
                    f"only {avail / GiB:.3g} GiB of memory is available")
    return est


def _refuse(experiment, est: Estimate, need: str, why: str) -> None:
    """Raise the one-line ConfigError naming the key that makes the run need ``need``."""
    lines = SAFETY * est.delay_line_bytes
    if lines > est.run_bytes - lines:  # the delay lines outweigh the rest of the run
        key, samples = est.largest_delay
        raise ConfigError(f"{key}: a delay line of {samples} samples makes the run need {need}, {why}")
    sim = experiment.sim
    raise ConfigError(f"sim.duration: {sim.duration:g} s at sim.dt = {sim.dt:g} s is {est.steps:.4g} steps, "
                      f"{need}, {why}")


def available_memory() -> int | None:
    """Bytes of memory a new allocation can get without swapping: Linux's ``MemAvailable``, capped by a
    cgroup v2 limit if there is one; None where neither can be read."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
                break
    except (OSError, ValueError):
        return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            free = int(limit) - used
            avail = free if avail is None else min(avail, free)
    except (OSError, ValueError):
        pass
    return avail


def check_grid_size(n: int, *, limit: int, what: str) -> None:
    """Refuse a grid (or one range axis) of ``n`` points over ``limit`` (``--max-points``), before expanding it."""
    if n > limit:
        raise ConfigError(f"{what}: {n:.4g} points, over the limit --max-points = {limit} (raise it to run anyway)")
