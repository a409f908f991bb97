"""The simulation loop: plant, operator, sensors, channel and coupling, sample by sample.

One sample k, at t = k dt (all forces held over [k, k+1), docs/algorithms.md §0)::

    x, v        <- MuJoCo state at k (qpos, qvel)
    f_h         <- operator(k, x_m, v_m)
    meas_m/s    <- sensors: (x, v, a, f) with noise, quantisation, estimator
    tx          <- coupling.emit_*(k, meas)
    rx          <- channel.transfer(k, tx)          # packets sent channel.delay samples ago
    tau_m/s     <- coupling.act_*(k, meas, rx)
    mj_step     (ctrl = tau_m, tau_s, f_h)          # MuJoCo integrates and produces f_e(k)
    record (x, v, f_h, f_e, tau) at k; stop cleanly if out of bounds (a device's workspace, sim.force_bound)

Mutable state lives in MjData, the channel's queues, the estimators, the operator's integral and the
coupling; everything else is fixed at construction. Nothing is logged per step.

Storage, in bounded memory: the final arrays are allocated before the loop, one float64 table
(signals, steps) per group (the base signals, the measured ones), whose rows are the returned signals (no
copy at the end). The loop writes each sample's row into a small chunk of :data:`CHUNK` rows with one
``struct.pack_into`` call (no Python object survives the sample); after each block of samples the chunk is
copied, transposed, into the table (:class:`_Table`), and so are the coupling's own signals
(:meth:`~teleop_mj.architectures.Coupling.flush`). A run thus needs little more than its final arrays:
8 bytes per sample and signal (``t``, the 8 base signals and ``x_ref``: 80 B/sample), where a list of
per-sample tuples took ~584 B/sample. The same block boundaries drive the ``on_block`` hook (live
streaming) and the progress report, so neither costs anything per sample.
"""
from __future__ import annotations

import itertools
import struct
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

from teleop_mj import architectures
from teleop_mj.core import channel
from teleop_mj.core import operator
from teleop_mj.core import resources
from teleop_mj.config import Experiment
from teleop_mj.core.metrics import compute_metrics
from teleop_mj.core.plant import Plant
from teleop_mj.core.progress import Progress
from teleop_mj.core.sensors import SideSensor
from teleop_mj.core.signals import BASE_SIGNALS, MEASURED_SIGNALS

__all__ = ["Result", "Simulation", "simulate", "BASE_SIGNALS", "CHUNK"]

#: Samples per storage chunk (a power of two: the loop indexes it with ``k & (CHUNK - 1)``). 4096 rows of
#: 8 doubles are 256 KiB; the transposed block copy costs a few ns per sample, once per 4096 samples.
CHUNK = 4096


class _Table:
    """Final storage of one group of 8 per-sample signals: the (8, steps) float64 table and its chunk.

    The loop writes sample k as ``pack(view, (k & mask) << 6, v0, ..., v7)``: one row of 8 doubles
    (64 bytes) of the (CHUNK, 8) chunk. :meth:`flush` copies rows k0..k1-1 (within one chunk) into
    columns k0..k1-1 of ``table``; ``table[j, :n]`` is then signal j, contiguous.
    """

    def __init__(self, steps: int, width: int = 8) -> None:
        if width != 8:  # the loop's ``<< 6`` is the 64-byte row
            raise ValueError("a _Table holds 8 signals")
        self.table = np.empty((width, steps))
        self.chunk = np.zeros((min(CHUNK, max(steps, 1)), width))  # k < steps: k & mask stays inside
        self.mask = CHUNK - 1
        self.view = memoryview(self.chunk).cast("B")  # bytes, for pack_into's offsets
        self.pack = struct.Struct(f"{width}d").pack_into

    def flush(self, k0: int, k1: int) -> None:
        j = k0 & self.mask
        self.table[:, k0:k1] = self.chunk[j:j + k1 - k0].T


@dataclass(frozen=True)
class Result:
    """A finished run.

    Attributes:
        experiment: the resolved config.
        signals: name -> (n,) array; ``t`` [s], positions [m], velocities [m/s], forces [N], and extras.
        metrics: name -> value (see :mod:`teleop_mj.core.metrics`).
        stable: True only when the run settled (``metrics["stability"] == "settled"``); False when it
            oscillates or diverged (left a device's workspace, ``sim.bound`` or ``sim.force_bound``: then
            ``signals`` stop at the sample that left).
        reason: why the run stopped ("completed" or what diverged); the class and its reason are
            ``metrics["stability"]`` and ``metrics["stability_reason"]`` (:mod:`teleop_mj.core.metrics`).
    """

    experiment: Experiment
    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]
    stable: bool
    reason: str
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def stability(self) -> str:
        """``settled``, ``oscillating`` or ``diverged`` (:func:`teleop_mj.core.metrics.classify_stability`)."""
        return self.metrics["stability"]


class Simulation:
    """Owns every part of one run. ``run()`` may be called once."""

    def __init__(self, experiment: Experiment) -> None:
        self.experiment = e = experiment
        self.steps = e.sim.steps
        self.dt = e.sim.dt
        # Independent streams per consumer (SeedSequence.spawn): adding a consumer never shifts another's draws.
        # rng_operator and rng_extra are reserved (a stochastic operator, future consumers): taking their
        # places keeps every existing stream, and so every seeded result, unchanged.
        seeds = np.random.SeedSequence(e.sim.seed).spawn(6)
        rngs = [np.random.default_rng(s) for s in seeds]
        self.rng_master, self.rng_slave, self.rng_operator, self.rng_extra, rng_ms, rng_sm = rngs
        self.coupling = architectures.create(e)  # no buffer before allocate()
        # Before anything of the run's length is allocated: a run over sim.max_memory_mb, or one that cannot
        # fit in the memory available now, is bad input (exit 2, one line), not a MemoryError (or the OOM
        # killer) minutes into the run.
        self.estimate = resources.check(e, coupling=self.coupling, physical=True)
        self.plant = Plant(e)
        self.operator = operator.create(e.operator, dt=self.dt, steps=self.steps)
        # environment.type force: an exogenous f_e(t), applied to the slave as -f_e (held over the sample).
        # spring: f_e(k) = Ke (x_s(k) - position) + Be v_s(k) + profile(t_k), likewise held (a passive
        # termination for the hybrid identification). Both are computed in the loop, not by MuJoCo.
        env = e.environment
        self.environment_force = (  # a memoryview: Python floats per index, 8 bytes per sample
            memoryview(operator.evaluate(env.profile, np.arange(self.steps) * self.dt))
            if env.type in ("force", "spring") and env.profile is not None
            else memoryview(np.zeros(self.steps)) if env.type == "spring" else None
        )
        self.environment_spring = (
            (env.stiffness, env.damping, env.position) if env.type == "spring" else (0.0, 0.0, 0.0)
        )
        self.sensor_m = SideSensor(e.sensors.master, dt=self.dt, steps=self.steps, rng=self.rng_master)
        self.sensor_s = SideSensor(e.sensors.slave, dt=self.dt, steps=self.steps, rng=self.rng_slave)
        c = self.coupling
        d_ms, d_sm = e.channel.delays
        common = dict(latency=c.latency, steps=self.steps, policy=c.loss_policy, held=c.held, combine=c.combine)
        self.ch_ms = channel.create(e.channel, direction="ms", delay=d_ms, idle=c.idle_master, rng=rng_ms, **common)
        self.ch_sm = channel.create(e.channel, direction="sm", delay=d_sm, idle=c.idle_slave, rng=rng_sm, **common)
        self._ran = False

    def trace_bytes(self) -> int:
        """Bytes the run's returned arrays take when it completes: 8 per sample and signal
        (:attr:`estimate`'s ``trace_bytes``, :mod:`teleop_mj.core.resources`)."""
        return self.estimate.trace_bytes

    def run(self, *, on_block: Callable[[int, int, np.ndarray], None] | None = None, block_steps: int = 0,
            progress: Progress | None = None) -> Result:
        """Simulate to the end (or to divergence).

        Args:
            on_block: optional hook, called as ``on_block(k0, k1, rows)`` each time samples ``k0 .. k1-1``
                are done: every ``block_steps`` samples and once for the last (possibly partial) block,
                also when the run diverges. ``rows`` is the run's (steps, 8) float64 trace in
                :data:`BASE_SIGNALS` order, a view of the final arrays: rows ``0 .. k1-1`` are final, the
                later ones not yet written (read it, do not modify it). Its time counts in ``us_per_step``.
            block_steps: samples per block (>= 1) when ``on_block`` is given.
            progress: updated with the samples done after every block (:data:`CHUNK` samples, or
                ``block_steps`` if smaller) and closed at the end; None: no report.

        ``timing``: ``loop_s`` the loop, ``collect_s`` the copies of the blocks into the final arrays (made
        during the loop, one per block) and the metrics after it.
        """
        if on_block is not None and block_steps < 1:
            raise ValueError(f"block_steps: must be >= 1 with on_block (got {block_steps})")
        if self._ran:
            raise RuntimeError("a Simulation runs once; build a new one")
        self._ran = True
        e = self.experiment
        steps, dt = self.steps, self.dt
        plant, coupling, human = self.plant, self.coupling, self.operator
        sm, ss = self.sensor_m, self.sensor_s
        model, data = plant.model, plant.data
        ix = plant.index
        qpos, qvel, ctrl, sensordata = data.qpos, data.qvel, data.ctrl, data.sensordata
        qfrc_applied, f_ext = data.qfrc_applied, self.environment_force
        iqm, iqs, idm, ids = ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s
        itm, its, ifh, ife = ix.tau_m, ix.tau_s, ix.f_h, ix.f_e
        nstep = plant.nstep
        fbound = e.sim.force_bound
        (lo_m, hi_m), (lo_s, hi_s) = _position_bounds(e)
        k_env, b_env, x_env = self.environment_spring
        f_env = 0.0

        import mujoco

        mj_step = mujoco.mj_step
        emit_m, emit_s = coupling.emit_master, coupling.emit_slave
        act_m, act_s = coupling.act_master, coupling.act_slave
        xfer_ms, xfer_sm = self.ch_ms.transfer, self.ch_sm.transfer
        human.reset()
        force = human.force
        ideal = sm.ideal and ss.ideal
        # Couplings whose packets are their measurements, over a zero-delay line: skip the calls.
        passthrough = (
            coupling.sends_measurements()
            and self.ch_ms.ideal and self.ch_sm.ideal
            and self.ch_ms.delay == 0 and self.ch_sm.delay == 0
        )
        measure_m, measure_s = sm.measure, ss.measure

        # ``.item`` gives Python floats: the whole step then runs on float arithmetic, ~25 % faster than
        # on numpy scalars (and the same IEEE doubles).
        qpos_at, qvel_at, sensor_at = qpos.item, qvel.item, sensordata.item
        x_m, x_s, v_m, v_s = qpos_at(iqm), qpos_at(iqs), qvel_at(idm), qvel_at(ids)
        sm.reset(x_m, v_m)
        ss.reset(x_s, v_s)
        f_e = float(sensordata[ife])
        coupling.reset((x_m, v_m, 0.0, 0.0), (x_s, v_s, 0.0, f_e))
        coupling.allocate(steps, chunk=CHUNK if coupling.chunked_signals else 0)

        base = _Table(steps)
        pack, view, mask = base.pack, base.view, base.mask
        meas = None if ideal else _Table(steps)
        pack_meas, view_meas = (None, None) if meas is None else (meas.pack, meas.view)
        rows = base.table.T  # what on_block sees: (steps, 8), row k = sample k
        reason = "completed"
        vm_prev, vs_prev = v_m, v_s
        inv_dt = 1.0 / dt
        flushed = 0  # samples copied into the final arrays
        flush_s = 0.0  # time spent copying [s]

        def flush(k0: int, k1: int) -> None:
            """Copy samples k0 .. k1-1 (inside one chunk) into the final arrays."""
            nonlocal flushed, flush_s
            t = time.perf_counter()
            base.flush(k0, k1)
            if meas is not None:
                meas.flush(k0, k1)
            coupling.flush(k0, k1)
            flushed = k1
            flush_s += time.perf_counter() - t

        def end_block(k0: int, k1: int) -> None:
            """Samples k0 .. k1-1 are done: into the final arrays, then the hook and the progress."""
            flush(k0, k1)
            if on_block is not None and (k1 % block_steps == 0 or k1 == steps):
                on_block((k1 - 1) // block_steps * block_steps, k1, rows)
            if progress is not None:
                progress.update(k1)

        # The blocks' ranges are iterated in C (chain): the Python generator runs once per block only.
        ks = itertools.chain.from_iterable(_blocks(steps, CHUNK, block_steps if on_block else 0, end_block))
        k = -1
        t0 = time.perf_counter()
        for k in ks:
            x_m = qpos_at(iqm)
            x_s = qpos_at(iqs)
            v_m = qvel_at(idm)
            v_s = qvel_at(ids)
            f_h = force(k, x_m, v_m)
            if ideal:
                meas_m = (x_m, v_m, (v_m - vm_prev) * inv_dt, f_h)
                meas_s = (x_s, v_s, (v_s - vs_prev) * inv_dt, f_e)
                vm_prev = v_m
                vs_prev = v_s
            else:
                meas_m = measure_m(k, x_m, v_m, f_h)
                meas_s = measure_s(k, x_s, v_s, f_e)
                pack_meas(view_meas, (k & mask) << 6, *meas_m, *meas_s)
            if passthrough:
                rx_s = meas_m
                rx_m = meas_s
            else:
                rx_s = xfer_ms(k, emit_m(k, meas_m))
                rx_m = xfer_sm(k, emit_s(k, meas_s))
            tau_m = act_m(k, meas_m, rx_m)
            tau_s = act_s(k, meas_s, rx_s)
            ctrl[itm] = tau_m
            ctrl[its] = tau_s
            ctrl[ifh] = f_h
            if f_ext is not None:
                # Exogenous (and, for a spring, state-feedback) environment force, held over the sample.
                f_env = f_ext[k] + k_env * (x_s - x_env) + b_env * v_s
                qfrc_applied[ids] = -f_env
            if nstep == 1:
                mj_step(model, data)  # the 3-argument overload costs ~0.4 µs more per call
            else:
                mj_step(model, data, nstep)
            f_e = sensor_at(ife) if f_ext is None else sensor_at(ife) + f_env
            pack(view, (k & mask) << 6, x_m, x_s, v_m, v_s, f_h, f_e, tau_m, tau_s)  # row k of the chunk
            # NaN fails every comparison, so this also catches non-finite values.
            if not (lo_m < x_m < hi_m and lo_s < x_s < hi_s and -fbound < tau_m < fbound and -fbound < tau_s < fbound):
                reason = f"diverged at t = {k * dt:.4f} s (sample {k}): " + _what_left(e, x_m, x_s, tau_m, tau_s)
                break
        n = k + 1  # the row of sample k is recorded before the bound check
        if flushed < n:  # the block cut short by a divergence
            flush(flushed, n)
            if on_block is not None:
                on_block((n - 1) // block_steps * block_steps, n, rows)
        loop_time = time.perf_counter() - t0 - flush_s
        if progress is not None:
            progress.update(n)
            progress.close()
        if reason == "completed" and plant.bad_qacc():
            reason = "diverged: MuJoCo reported a bad acceleration (mjWARN_BADQACC)"

        t1 = time.perf_counter()
        # Views of the final tables: no copy (a diverged run's views keep the whole allocation, whose
        # unwritten pages the OS never had to provide).
        signals: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
        for j, name in enumerate(BASE_SIGNALS):
            signals[name] = base.table[j, :n]
        if human.x_ref is not None:
            signals["x_ref"] = human.x_ref[:n]
        if meas is not None:
            for j, name in enumerate(MEASURED_SIGNALS):
                signals[name] = meas.table[j, :n]
        signals.update(coupling.signals(n))
        signals.update(coupling.derived_signals(signals))
        for tag, line in (("ms", self.ch_ms), ("sm", self.ch_sm)):
            for key, values in line.stats(n).items():
                signals[f"channel_{tag}_{key}"] = values
        metrics = compute_metrics(e, signals, stop_reason=reason)
        stable = metrics["stable"]
        metrics.update(coupling.metrics(signals))
        metrics["steps"] = n
        metrics["us_per_step"] = loop_time / max(n, 1) * 1e6
        timing = {"loop_s": loop_time, "collect_s": flush_s + time.perf_counter() - t1}
        return Result(experiment=e, signals=signals, metrics=metrics, stable=stable, reason=reason, timing=timing)


def _blocks(steps: int, chunk: int, every: int, end: Callable[[int, int], None]) -> Iterator[range]:
    """The ranges of samples that cover ``range(steps)``, cut at every multiple of ``chunk`` and of ``every``
    (0: none); ``end(k0, k1)`` runs when the next range is asked for, i.e. when the loop has finished
    sample k1 - 1 and asks for sample k1 (and after the last range). A loop that breaks never gets it
    for its last, partial range."""
    k0 = 0
    while k0 < steps:
        k1 = min(steps, (k0 // chunk + 1) * chunk)
        if every:
            k1 = min(k1, (k0 // every + 1) * every)
        yield range(k0, k1)
        end(k0, k1)
        k0 = k1


def _position_bounds(e: Experiment) -> tuple[tuple[float, float], tuple[float, float]]:
    """The open intervals x_m and x_s must stay in [m]: each device's workspace within (-sim.bound, sim.bound)."""
    b = e.sim.bound
    return tuple((max(lo, -b), min(hi, b)) for lo, hi in (e.master.workspace, e.slave.workspace))


def _what_left(e: Experiment, x_m: float, x_s: float, tau_m: float, tau_s: float) -> str:
    """Which bound the last sample crossed, for the stop reason (called once, after the loop broke)."""
    for side, x, (lo, hi), ws in (("master", x_m, _position_bounds(e)[0], e.master.workspace),
                                  ("slave", x_s, _position_bounds(e)[1], e.slave.workspace)):
        if not lo < x < hi:
            below = not x > lo  # NaN counts as below ("lo" names a key as well as "hi" would)
            key = f"{side}.workspace" if (lo == ws[0] if below else hi == ws[1]) else "sim.bound"
            return f"x_{side[0]} = {x:.4g} m left the {side}'s range ({lo:g}, {hi:g}) m ({key})"
    for side, tau in (("m", tau_m), ("s", tau_s)):
        if not -e.sim.force_bound < tau < e.sim.force_bound:
            return f"tau_{side} = {tau:.4g} N left sim.force_bound ({e.sim.force_bound:g} N)"
    return "left its bounds"  # unreachable: the loop broke on one of the above


def simulate(experiment: Experiment) -> Result:
    """Run one experiment to the end (or to divergence) and return its trace and metrics."""
    return Simulation(experiment).run()
