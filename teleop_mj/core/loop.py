"""One run: the plant, operator, sensors, channel and coupling built from a config, stepped by the engine.

One sample k, at t = k dt (all forces held over [k, k+1), docs/algorithms.md §0), is one pass of the
compiled engine (:mod:`teleop_mj.core.engine`)::

    x, v        <- MuJoCo state at k (qpos, qvel)
    f_h         <- operator(k, x_m, v_m)
    meas_m/s    <- sensors: (x, v, a, f) with noise, quantisation, estimator
    tx          <- coupling emit_m / emit_s (k, meas)
    rx          <- channel: the packets sent channel.delay samples ago (or the network schedule's)
    tau_m/s     <- coupling act_m / act_s (k, meas, rx)
    mj_step     (ctrl = tau_m, tau_s, f_h)          # MuJoCo integrates and produces f_e(k)
    record (x, v, f_h, f_e, tau) at k; stop cleanly if out of bounds (a device's workspace, sim.force_bound)

Mutable state lives in MjData, the channel's queues, the estimators, the operator's integral and the
coupling; everything else is fixed at construction. Nothing is logged per step.

Storage: the final arrays are allocated before the loop, one float64 table (signals, steps) per group
(the base signals, the measured ones, each side's coupling signals), whose rows are the returned signals
(no copy at the end); the engine writes sample k straight into column k. A run thus needs little more than
its final arrays: 8 bytes per sample and signal. Python runs once per block of :data:`CHUNK` samples (or
``block_steps``): the ``on_block`` hook (live streaming) and the progress report cost nothing per sample.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.core import channel, engine, operator, resources
from teleop_mj.core.couplings import spec_of
from teleop_mj.core.metrics import compute_metrics
from teleop_mj.core.plant import Plant
from teleop_mj.core.progress import Progress
from teleop_mj.core.sensors import SideSensor, measure
from teleop_mj.core.signals import BASE_SIGNALS, MEASURED_SIGNALS

__all__ = ["Result", "Simulation", "simulate", "BASE_SIGNALS", "CHUNK"]

#: Samples per engine call (the progress report's granularity).
CHUNK = 4096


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
        self.spec = spec = spec_of(e.architecture.type)
        self.coupling = spec
        # Before anything of the run's length is allocated: a run over sim.max_memory_mb, or one that cannot
        # fit in the memory available now, is bad input (exit 2, one line), not a MemoryError (or the OOM
        # killer) minutes into the run.
        self.estimate = resources.check(e, coupling=spec, physical=True)
        self.plant = Plant(e)
        self.operator = operator.create(e.operator, dt=self.dt, steps=self.steps)
        both_ideal = e.sensors.master.ideal and e.sensors.slave.ideal
        self.sensor_m = SideSensor(e.sensors.master, dt=self.dt, steps=self.steps, rng=self.rng_master,
                                   both_ideal=both_ideal)
        self.sensor_s = SideSensor(e.sensors.slave, dt=self.dt, steps=self.steps, rng=self.rng_slave,
                                   both_ideal=both_ideal)
        self.p_m, self.p_s = (np.ascontiguousarray(p, dtype=float) for p in spec.params(e))
        self.idle_ms, self.idle_sm = spec.idle_packets(e)
        d_ms, d_sm = e.channel.delays
        self.ch_ms = channel.create(e.channel, direction="ms", delay=d_ms, latency=spec.latency, steps=self.steps,
                                    rng=rng_ms, policy=spec.loss_policy)
        self.ch_sm = channel.create(e.channel, direction="sm", delay=d_sm, latency=spec.latency, steps=self.steps,
                                    rng=rng_sm, policy=spec.loss_policy)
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

        ``timing``: ``loop_s`` the loop, ``collect_s`` the signals and metrics after it.
        """
        if on_block is not None and block_steps < 1:
            raise ValueError(f"block_steps: must be >= 1 with on_block (got {block_steps})")
        if self._ran:
            raise RuntimeError("a Simulation runs once; build a new one")
        self._ran = True
        e, spec = self.experiment, self.spec
        steps, dt = self.steps, self.dt
        plant, human = self.plant, self.operator
        sm, ss = self.sensor_m, self.sensor_s
        model, data = plant.model, plant.data
        ix = plant.index
        index = np.array([[ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s, ix.tau_m, ix.tau_s, ix.f_h, ix.f_e]],
                         dtype=np.int64)
        x_m, x_s = float(data.qpos[ix.qpos_m]), float(data.qpos[ix.qpos_s])
        v_m, v_s = float(data.qvel[ix.dof_m]), float(data.qvel[ix.dof_s])
        f_e0 = float(data.sensordata[ix.f_e])
        s_m = np.zeros((1, max(len(spec.master.state), 1)))
        s_s = np.zeros((1, max(len(spec.slave.state), 1)))
        if spec.reset is not None:
            spec.reset(e, self.p_m, self.p_s, s_m[0], s_s[0], np.array([x_m, v_m, 0.0, 0.0]),
                       np.array([x_s, v_s, 0.0, f_e0]))
        n_m, n_s = len(spec.master.signals), len(spec.slave.signals)
        tab_m, tab_s = np.empty((1, n_m, steps)), np.empty((1, n_s, steps))
        base = np.empty((1, 8, steps))
        ideal = sm.ideal and ss.ideal
        measured = np.empty((1, 8, 0 if ideal else steps))
        env = e.environment
        env_kind = np.array([1 if env.type in ("force", "spring") else 0], dtype=np.int64)
        env_par = np.zeros((1, 3))
        if env.type == "spring":
            env_par[0] = (env.stiffness, env.damping, env.position)
        if env.type in ("force", "spring") and env.profile is not None:
            env_prof = operator.evaluate(env.profile, np.arange(steps) * dt)[None, :].copy()
        else:
            env_prof = np.zeros((1, steps if env_kind[0] else 0))
        (lo_m, hi_m), (lo_s, hi_s) = _position_bounds(e)
        bounds = np.array([[lo_m, hi_m, lo_s, hi_s]], dtype=float)
        lines = [self.ch_ms, self.ch_sm]
        rings = [np.zeros((line.ring_rows, 1, width)) for line, width in
                 zip(lines, (spec.packet_ms.width, spec.packet_sm.width))]
        idle = [self.idle_ms[None, :].copy(), self.idle_sm[None, :].copy()]
        last = [i.copy() for i in idle]
        rx_s, rx_m = np.zeros_like(idle[0]), np.zeros_like(idle[1])
        have = [np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)]
        hold = 1 if self.ch_ms.hold else 0
        state = dict(
            op_s=np.zeros((1, max(human.state_size, 1))),
            sen_ms=sm.initial_state(x_m, v_m)[None, :].copy(), sen_ss=ss.initial_state(x_s, v_s)[None, :].copy(),
        )
        meas_m, meas_s = np.zeros((1, 4)), np.zeros((1, 4))
        tx_ms, tx_sm = np.zeros((1, spec.packet_ms.width)), np.zeros((1, spec.packet_sm.width))
        tau_m, tau_s = np.zeros((1, 1)), np.zeros((1, 1))
        sig_m, sig_s = np.zeros((1, n_m)), np.zeros((1, n_s))
        f_e = np.array([f_e0])
        done = np.full(1, -1, dtype=np.int64)
        status = np.zeros(1, dtype=np.int64)
        nstep = plant.nstep
        args_head = (engine.mj_step_address(), model._address, data._address, nstep,
                     data.qpos, data.qvel, data.ctrl, data.sensordata, data.qfrc_applied, index,
                     human.law, human.params[None, :].copy(), state["op_s"], human.ref[None, :],
                     measure, sm.params[None, :].copy(), state["sen_ms"], sm.noise[None],
                     measure, ss.params[None, :].copy(), state["sen_ss"], ss.noise[None],
                     spec.master.emit, spec.master.act, self.p_m[None, :].copy(), s_m, sig_m,
                     spec.slave.emit, spec.slave.act, self.p_s[None, :].copy(), s_s, sig_s)
        line_args = []
        for line, ring, lst, hv, rx, idl in ((self.ch_ms, rings[0], last[0], have[0], rx_s, idle[0]),
                                              (self.ch_sm, rings[1], last[1], have[1], rx_m, idle[1])):
            line_args += [np.array([line.kind], dtype=np.int64), np.array([line.delay], dtype=np.int64),
                          line.ptr[None, :], line.src[None, :], ring, lst, hv, rx, idl, line.lost[None, :]]
        args_tail = (spec.packet_ms.summed_mask(), spec.packet_sm.summed_mask(), hold,
                     meas_m, meas_s, tx_ms, tx_sm, tau_m, tau_s, f_e,
                     env_kind, env_par, env_prof, bounds, float(e.sim.force_bound),
                     base, measured, 0 if ideal else 1, tab_m, tab_s, done, status, 1)
        run_block = engine.run_block
        # compiled on first use (or loaded from the cache): outside the loop's timing
        engine.prepare(human.law, measure, spec.master.emit, spec.master.act, spec.slave.emit, spec.slave.act)
        rows = base[0].T  # what on_block sees: (steps, 8), row k = sample k
        every = block_steps if on_block is not None else 0
        hook_s = 0.0
        k = 0
        t0 = time.perf_counter()
        while k < steps:
            k1 = min(steps, (k // CHUNK + 1) * CHUNK)
            if every:
                k1 = min(k1, (k // every + 1) * every)
            k_next = run_block(k, k1, *args_head, *line_args, *args_tail)
            n_done = k_next if done[0] < 0 else int(done[0])
            th = time.perf_counter()
            if on_block is not None and (n_done % every == 0 or n_done == steps or done[0] >= 0):
                on_block((n_done - 1) // every * every, n_done, rows)
            if progress is not None:
                progress.update(n_done)
            hook_s += time.perf_counter() - th
            k = k_next
            if done[0] >= 0:
                break
        n = int(done[0]) if done[0] >= 0 else steps
        loop_time = time.perf_counter() - t0
        if progress is not None:
            progress.update(n)
            progress.close()
        reason = "completed"
        if done[0] >= 0:
            k = n - 1
            r = base[0, :, k]
            reason = f"diverged at t = {k * dt:.4f} s (sample {k}): " + _what_left(e, r[0], r[1], r[6], r[7])
        elif plant.bad_qacc():
            reason = "diverged: MuJoCo reported a bad acceleration (mjWARN_BADQACC)"

        t1 = time.perf_counter()
        # Views of the final tables: no copy (a diverged run's views keep the whole allocation, whose
        # unwritten pages the OS never had to provide).
        signals: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
        for j, name in enumerate(BASE_SIGNALS):
            signals[name] = base[0, j, :n]
        if human.x_ref is not None:
            signals["x_ref"] = human.x_ref[:n]
        if not ideal:
            for j, name in enumerate(MEASURED_SIGNALS):
                signals[name] = measured[0, j, :n]
        for j, name in enumerate(spec.master.signals):
            signals[name] = tab_m[0, j, :n]
        for j, name in enumerate(spec.slave.signals):
            signals[name] = tab_s[0, j, :n]
        if spec.derive is not None:
            signals.update(spec.derive(signals))
        for tag, line in (("ms", self.ch_ms), ("sm", self.ch_sm)):
            if line.age is not None:
                signals[f"channel_{tag}_age"] = line.age[:n]
        metrics = compute_metrics(e, signals, stop_reason=reason)
        stable = metrics["stable"]
        if spec.metrics is not None:
            metrics.update(spec.metrics(e, signals))
        metrics["steps"] = n
        metrics["us_per_step"] = loop_time / max(n, 1) * 1e6
        timing = {"loop_s": loop_time, "collect_s": time.perf_counter() - t1, "hook_s": hook_s}
        return Result(experiment=e, signals=signals, metrics=metrics, stable=stable, reason=reason, timing=timing)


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
