"""The simulation loop: plant, operator, sensors, channel and coupling, sample by sample.

One sample k, at t = k dt (all forces held over [k, k+1), ALGORITHMS.md §0)::

    x, v        <- MuJoCo state at k (qpos, qvel)
    f_h         <- operator(k, x_m, v_m)
    meas_m/s    <- sensors: (x, v, a, f) with noise, quantisation, estimator
    tx          <- coupling.emit_*(k, meas)
    rx          <- channel.transfer(k, tx)          # packets sent channel.delay samples ago
    tau_m/s     <- coupling.act_*(k, meas, rx)
    mj_step     (ctrl = tau_m, tau_s, f_h)          # MuJoCo integrates and produces f_e(k)
    record (x, v, f_h, f_e, tau) at k; stop cleanly if out of bounds (a device's workspace, sim.force_bound)

Mutable state lives in MjData, the channel's queues, the estimators, the operator's integral and the
coupling; everything else is fixed at construction. Nothing is logged per step: the trace is kept in
Python lists and turned into arrays at the end.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

from teleop_mj import architectures, channel, operator
from teleop_mj.config import Experiment
from teleop_mj.metrics import compute_metrics
from teleop_mj.plant import Plant
from teleop_mj.sensors import SideSensor

__all__ = ["Result", "Simulation", "simulate", "BASE_SIGNALS"]

#: Signals every run records (contract), in the order of the per-sample row.
BASE_SIGNALS = ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s")
#: Extra signals when a side's sensors are not ideal: what the controllers saw.
MEASURED_SIGNALS = ("x_m_meas", "v_m_est", "a_m_est", "f_h_meas", "x_s_meas", "v_s_est", "a_s_est", "f_e_meas")


@dataclass(frozen=True)
class Result:
    """A finished run.

    Attributes:
        experiment: the resolved config.
        signals: name -> (n,) array; ``t`` [s], positions [m], velocities [m/s], forces [N], and extras.
        metrics: name -> value (see :mod:`teleop_mj.metrics`).
        stable: True only when the run settled (``metrics["stability"] == "settled"``); False when it
            oscillates or diverged (left a device's workspace, ``sim.bound`` or ``sim.force_bound``: then
            ``signals`` stop at the sample that left).
        reason: why the run stopped ("completed" or what diverged); the class and its reason are
            ``metrics["stability"]`` and ``metrics["stability_reason"]`` (:mod:`teleop_mj.metrics`).
    """

    experiment: Experiment
    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]
    stable: bool
    reason: str
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def stability(self) -> str:
        """``settled``, ``oscillating`` or ``diverged`` (:func:`teleop_mj.metrics.classify_stability`)."""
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
        self.plant = Plant(e)
        self.coupling = architectures.create(e)
        self.operator = operator.create(e.operator, dt=self.dt, steps=self.steps)
        # environment.type force: an exogenous f_e(t), applied to the slave as -f_e (held over the sample).
        env = e.environment
        self.environment_force = (
            operator.evaluate(env.profile, np.arange(self.steps) * self.dt).tolist()
            if env.type == "force" and env.profile is not None else None
        )
        self.sensor_m = SideSensor(e.sensors.master, dt=self.dt, steps=self.steps, rng=self.rng_master)
        self.sensor_s = SideSensor(e.sensors.slave, dt=self.dt, steps=self.steps, rng=self.rng_slave)
        c = self.coupling
        d_ms, d_sm = e.channel.delays
        common = dict(latency=c.latency, steps=self.steps, policy=c.loss_policy, held=c.held, combine=c.combine)
        self.ch_ms = channel.create(e.channel, direction="ms", delay=d_ms, idle=c.idle_master, rng=rng_ms, **common)
        self.ch_sm = channel.create(e.channel, direction="sm", delay=d_sm, idle=c.idle_slave, rng=rng_sm, **common)
        self._ran = False

    def run(self, *, on_block: Callable[[int, int, list], None] | None = None, block_steps: int = 0) -> Result:
        """Simulate to the end (or to divergence).

        Args:
            on_block: optional hook, called as ``on_block(k0, k1, rows)`` each time samples ``k0 .. k1-1``
                are done: every ``block_steps`` samples and once for the last (possibly partial) block,
                also when the run diverges. ``rows`` is the loop's list of per-sample tuples in
                :data:`BASE_SIGNALS` order (read it, do not modify it). Its time counts in ``us_per_step``.
                None (default): the loop is exactly the plain loop, with no per-block work at all.
            block_steps: samples per block (>= 1) when ``on_block`` is given.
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
        coupling.allocate(steps)

        rows: list[tuple] = []
        append = rows.append
        meas_rows: list[tuple] | None = None if ideal else []
        reason = "completed"
        vm_prev, vs_prev = v_m, v_s
        inv_dt = 1.0 / dt

        ks = range(steps) if on_block is None else _blocks(steps, block_steps, on_block, rows)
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
                meas_rows.append(meas_m + meas_s)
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
                qfrc_applied[ids] = -f_ext[k]  # exogenous environment force, held over the sample
            if nstep == 1:
                mj_step(model, data)  # the 3-argument overload costs ~0.4 µs more per call
            else:
                mj_step(model, data, nstep)
            f_e = sensor_at(ife) if f_ext is None else sensor_at(ife) + f_ext[k]
            append((x_m, x_s, v_m, v_s, f_h, f_e, tau_m, tau_s))
            # NaN fails every comparison, so this also catches non-finite values.
            if not (lo_m < x_m < hi_m and lo_s < x_s < hi_s and -fbound < tau_m < fbound and -fbound < tau_s < fbound):
                reason = f"diverged at t = {k * dt:.4f} s (sample {k}): " + _what_left(e, x_m, x_s, tau_m, tau_s)
                break
        if on_block is not None and reason != "completed":  # the block cut short by the divergence
            on_block((len(rows) - 1) // block_steps * block_steps, len(rows), rows)
        loop_time = time.perf_counter() - t0
        n = len(rows)
        if reason == "completed" and plant.bad_qacc():
            reason = "diverged: MuJoCo reported a bad acceleration (mjWARN_BADQACC)"

        t1 = time.perf_counter()
        width = len(BASE_SIGNALS)
        table = np.fromiter(itertools.chain.from_iterable(rows), dtype=float, count=n * width).reshape(n, width)
        signals: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
        for j, name in enumerate(BASE_SIGNALS):
            signals[name] = table[:, j].copy()
        if human.x_ref is not None:
            signals["x_ref"] = np.asarray(human.x_ref[:n], dtype=float)
        if meas_rows is not None:
            mt = np.array(meas_rows, dtype=float).reshape(-1, len(MEASURED_SIGNALS))[:n]
            for j, name in enumerate(MEASURED_SIGNALS):
                signals[name] = mt[:, j].copy()
        signals.update(coupling.signals(n))
        for tag, line in (("ms", self.ch_ms), ("sm", self.ch_sm)):
            for key, values in line.stats(n).items():
                signals[f"channel_{tag}_{key}"] = values
        metrics = compute_metrics(e, signals, stop_reason=reason)
        stable = metrics["stable"]
        metrics.update(coupling.metrics(signals))
        metrics["steps"] = n
        metrics["us_per_step"] = loop_time / max(n, 1) * 1e6
        timing = {"loop_s": loop_time, "collect_s": time.perf_counter() - t1}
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
            below = not x > lo  # NaN counts as above: "hi" names a key as well as "lo" would
            key = f"{side}.workspace" if (lo == ws[0] if below else hi == ws[1]) else "sim.bound"
            return f"x_{side[0]} = {x:.4g} m left the {side}'s range ({lo:g}, {hi:g}) m ({key})"
    for side, tau in (("m", tau_m), ("s", tau_s)):
        if not -e.sim.force_bound < tau < e.sim.force_bound:
            return f"tau_{side} = {tau:.4g} N left sim.force_bound ({e.sim.force_bound:g} N)"
    return "left its bounds"  # unreachable: the loop broke on one of the above


def _blocks(steps: int, block_steps: int, on_block: Callable[[int, int, list], None], rows: list) -> Iterator[int]:
    """``range(steps)``, calling ``on_block(k0, k1, rows)`` when the loop asks for the first sample after a
    block (so the block's rows have been appended) and after the last one."""
    for k0 in range(0, steps, block_steps):
        yield from range(k0, min(k0 + block_steps, steps))
        on_block(k0, len(rows), rows)


def simulate(experiment: Experiment) -> Result:
    """Run one experiment to the end (or to divergence) and return its trace and metrics."""
    return Simulation(experiment).run()
