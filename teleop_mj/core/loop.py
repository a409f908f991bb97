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

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import mujoco
import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.core import channel, engine, operator, resources
from teleop_mj.config.task import articulated, axis_labels, task_axes
from teleop_mj.core.couplings import CouplingSpec, spec_of
from teleop_mj.core.couplings.spec import layout_size
from teleop_mj.core.metrics import compute_metrics
from teleop_mj.core.plant import Plant
from teleop_mj.core.progress import Progress
from teleop_mj.core.sensors import SideSensor, measure
from teleop_mj.core.signals import BASE_SIGNALS, MEASURED_SIGNALS
from teleop_mj.core.task_space import TaskPlant, Wiring
from teleop_mj.errors import ConfigError

__all__ = ["Result", "Simulation", "simulate", "Batch", "WorldParts", "world_parts", "BASE_SIGNALS", "CHUNK",
           "scene_wiring", "reads_constraint_force",
           "paced_only"]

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


@dataclass(frozen=True)
class WorldParts:
    """What one experiment brings to the engine besides the model: its operator, sensors, coupling parameters
    and channel lines, built in one place for a single run (:class:`Simulation`) and for every world of
    :mod:`teleop_mj.core.worlds`, from the same seeded streams, so a world equals its single run.

    Attributes:
        experiment: the resolved config; spec: its coupling.
        operator: the operator law and data; sensor_m, sensor_s: the sides' measurement.
        p_m, p_s: the coupling's parameter vectors (n_p,); idle_ms, idle_sm: the idle packets (P,).
        ch_ms, ch_sm: the two channel lines.
    """

    experiment: Experiment
    spec: CouplingSpec
    operator: operator.Operator
    sensor_m: SideSensor
    sensor_s: SideSensor
    p_m: np.ndarray
    p_s: np.ndarray
    idle_ms: np.ndarray
    idle_sm: np.ndarray
    ch_ms: channel.Line
    ch_sm: channel.Line


def world_parts(e: Experiment) -> WorldParts:
    """Build one experiment's operator, sensors, coupling parameters and channel lines (see
    :class:`WorldParts`). Independent streams per consumer (``SeedSequence.spawn``: master sensor, slave
    sensor, two reserved for a stochastic operator and future consumers, the ms and the sm line): adding a
    consumer never shifts another's draws, so every seeded result stays unchanged."""
    steps, dt = e.sim.steps, e.sim.dt
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(e.sim.seed).spawn(6)]
    rng_master, rng_slave, _, _, rng_ms, rng_sm = rngs
    spec = spec_of(e.architecture.type)
    d = task_axes(e)
    if spec.max_axes is not None and d > spec.max_axes:
        raise ConfigError(f"architecture.type: {spec.name} supports at most {spec.max_axes} task axis(es); the "
                          f"devices' task has {d}")
    both_ideal = e.sensors.master.ideal and e.sensors.slave.ideal
    sm = SideSensor(e.sensors.master, dt=dt, steps=steps, rng=rng_master, both_ideal=both_ideal, d=d,
                    key="sensors.master")
    ss = SideSensor(e.sensors.slave, dt=dt, steps=steps, rng=rng_slave, both_ideal=both_ideal, d=d,
                    key="sensors.slave")
    p_m, p_s = (np.ascontiguousarray(p, dtype=float) for p in spec.params(e))
    if spec.idle is None:
        idle_ms, idle_sm = np.zeros(spec.packet_ms.size(d)), np.zeros(spec.packet_sm.size(d))
    else:
        idle_ms, idle_sm = spec.idle_packets(e)
    d_ms, d_sm = e.channel.delays
    ch_ms = channel.create(e.channel, direction="ms", delay=d_ms, latency=spec.latency, steps=steps, rng=rng_ms,
                           policy=spec.loss_policy)
    ch_sm = channel.create(e.channel, direction="sm", delay=d_sm, latency=spec.latency, steps=steps, rng=rng_sm,
                           policy=spec.loss_policy)
    return WorldParts(e, spec, operator.create(e.operator, dt=dt, steps=steps, d=d), sm, ss, p_m, p_s, idle_ms,
                      idle_sm, ch_ms, ch_sm)


def _stack3(rows: Sequence[np.ndarray]) -> np.ndarray:
    """(W, d, width) C-contiguous from (d, n) rows, zero-padded to the widest (a view for one world)."""
    if len(rows) == 1 and rows[0].flags.c_contiguous:
        return rows[0][None]
    width = max(r.shape[1] for r in rows)
    out = np.zeros((len(rows), rows[0].shape[0], width))
    for i, r in enumerate(rows):
        out[i, :, :r.shape[1]] = r
    return out


def scene_wiring(model, data, index: np.ndarray) -> Wiring:
    """The engine's wiring of the 1-DoF scene (one slide joint per device, read from qpos/qvel, mj_step
    after the laws): ``index`` (W, 8) of :data:`teleop_mj.core.engine.INDEX_FIELDS`, d = 1.

    f_e is read as ``-qfrc_constraint[dof_s]`` (:func:`reads_constraint_force`), else from the ``f_e``
    sensor's address in ``index``."""
    W = index.shape[0]
    ix = np.array(index, dtype=np.int64).reshape(W, 8, 1)
    if reads_constraint_force(model):
        ix[:, 7] = ix[:, 3]  # the slave's dof
        fe_gain, fsrc = np.full((W, 1), -1.0), data.qfrc_constraint
    else:
        fe_gain, fsrc = np.ones((W, 1)), data.sensordata
    return Wiring(index=ix, fe_gain=fe_gain, xsrc=data.qpos, vsrc=data.qvel, fsrc=fsrc, split=0, vector=False,
                  qadr=np.zeros((W, 0), dtype=np.int64), dof_row=np.full(model.nv, -1, dtype=np.int64))


def reads_constraint_force(model) -> bool:
    """True when the 1-DoF scene's f_e is read as ``-qfrc_constraint[dof_s]`` rather than from its
    ``jointlimitfrc`` sensor. The wall is the slave joint's upper limit (Jacobian -1) and nothing else
    constrains that dof, so this is the limit force itself, bit for bit the sensor's value, without
    MuJoCo's per-sensor scan of every constraint row (O(N^2) over N worlds of one model). Not with RK4:
    its later stages overwrite ``qfrc_constraint`` while the sensors keep the step's start
    (``tests/test_plant.py``)."""
    return model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4


def _stack(rows: Sequence[np.ndarray], *, dtype=float, width: int | None = None) -> np.ndarray:
    """(W, width) C-contiguous, rows left-aligned and zero-padded to the widest (or ``width``)."""
    width = max([len(r) for r in rows] + [width or 0, 1])
    if len(rows) == 1:  # one world (a single run): a view, never a copy of a run-length array
        row = np.asarray(rows[0])
        if len(row) == width and row.dtype == np.dtype(dtype) and row.flags.c_contiguous:
            return row[None, :]
    out = np.zeros((len(rows), width), dtype=dtype)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


class Batch:
    """The engine's arrays for W worlds of one structure stepped by one ``MjData``, and their results.

    One place builds what :func:`teleop_mj.core.engine.run_block` takes (parameters, states, channel lines,
    tables) from the worlds' :class:`WorldParts`, and forms each world's :class:`Result` from the tables:
    a single run is the batch of one world (:class:`Simulation`), a lockstep model the batch of N
    (:mod:`teleop_mj.core.worlds`). Rows are padded to the widest world: a constant line never reads its
    schedule, a ring of more than delay + 1 rows delivers the same packets.

    Args:
        parts: the worlds' parts, in index order; spec: their coupling (one for all).
        model, data: the MuJoCo model and its data (state at t = 0, sensors valid: after ``mj_forward``).
        index: (W, 8) int64, each world's MjData addresses (:data:`teleop_mj.core.engine.INDEX_FIELDS`).
        stop_on_first: 1 stops the block at the first world that leaves its bounds (a single run), 0 lets
            the others go on (worlds).
    """

    def __init__(self, parts: list[WorldParts], spec, *, model, data, index: np.ndarray | None = None, nstep: int,
                 stop_on_first: int, wiring: Wiring | None = None) -> None:
        self.parts, self.spec = parts, spec
        e0 = parts[0].experiment
        self.W = W = len(parts)
        self.steps = steps = e0.sim.steps
        self.dt = e0.sim.dt
        if wiring is None:
            wiring = scene_wiring(model, data, index)
        self.wiring = wr = wiring
        ix = wr.index
        self.d = d = ix.shape[2]
        sens = wr.fsrc
        x_m, x_s = wr.xsrc[ix[:, 0]], wr.xsrc[ix[:, 1]]  # (W, d) copies (fancy indexing)
        v_m, v_s = wr.vsrc[ix[:, 2]], wr.vsrc[ix[:, 3]]
        f_e = np.where(ix[:, 7] >= 0, wr.fe_gain * sens[np.maximum(ix[:, 7], 0)] if sens.size else 0.0, 0.0)
        f_e = np.ascontiguousarray(f_e, dtype=float) + 0.0  # -0.0 (an idle constraint force, negated) -> +0.0, as the engine
        n_sm = max(layout_size(spec.master.state, spec.master.vector_state, d), 1)
        n_ss = max(layout_size(spec.slave.state, spec.slave.vector_state, d), 1)
        p_m, p_s = _stack([p.p_m for p in parts]), _stack([p.p_s for p in parts])
        s_m, s_s = np.zeros((W, n_sm)), np.zeros((W, n_ss))
        zeros = np.zeros(d)
        if spec.reset is not None:
            for w, p in enumerate(parts):
                spec.reset(p.experiment, p_m[w], p_s[w], s_m[w], s_s[w],
                           np.concatenate([x_m[w], v_m[w], zeros, zeros]),
                           np.concatenate([x_s[w], v_s[w], zeros, f_e[w]]))
        n_m = layout_size(spec.master.signals, spec.master.vector_signals, d)
        n_s = layout_size(spec.slave.signals, spec.slave.vector_signals, d)
        self.tab_m, self.tab_s = np.empty((W, n_m, steps)), np.empty((W, n_s, steps))
        self.base = np.empty((W, 8 * d, steps))
        self.ideal = [p.sensor_m.ideal and p.sensor_s.ideal for p in parts]
        # one flag for all worlds: a world with ideal sensors records them too, and its Result leaves them out
        self.measured = np.empty((W, 8 * d, 0 if all(self.ideal) else steps))
        n_q = wr.qadr.shape[1]
        self.tab_q = np.empty((W, n_q + (len(wr.joints_m) + len(wr.joints_s) if n_q else 0), steps if n_q else 0))
        env_kind = np.zeros(W, dtype=np.int64)
        env_par = np.zeros((W, 3))
        profiles: list[np.ndarray] = []
        bounds = np.empty((W, 4))
        for w, p in enumerate(parts):
            env = p.experiment.environment
            # environment.type force: an exogenous f_e(t), applied to the slave as -f_e (held over the
            # sample); spring: f_e(k) = Ke (x_s(k) - position) + Be v_s(k) + profile(t_k), likewise held (a
            # passive termination for the hybrid identification). The engine computes both, not MuJoCo.
            env_kind[w] = 1 if env.type in ("force", "spring") else 0
            if env.type == "spring":
                env_par[w] = (env.stiffness, env.damping, env.position)
            if env_kind[w] and env.profile is not None:
                profiles.append(operator.evaluate(env.profile, np.arange(steps) * self.dt))
            else:
                profiles.append(np.zeros(steps if env_kind[w] else 0))
            (lo_m, hi_m), (lo_s, hi_s) = _position_bounds(p.experiment)
            bounds[w] = (lo_m, hi_m, lo_s, hi_s)
        env_prof = _stack(profiles) if env_kind.any() else np.zeros((W, 0))
        # Per line: kind, delay, ptr, src, ring (R, W, P), last, have, rx (rx_s for ms, rx_m for sm), idle, lost.
        line_args = []
        for tag, width in (("ms", spec.packet_ms.size(d)), ("sm", spec.packet_sm.size(d))):
            lines = [getattr(p, f"ch_{tag}") for p in parts]
            idle = _stack([getattr(p, f"idle_{tag}") for p in parts], width=width)
            lost = (_stack([ln.lost for ln in lines], dtype=np.uint8) if any(len(ln.lost) for ln in lines)
                    else np.zeros((W, 0), dtype=np.uint8))
            line_args += [np.array([ln.kind for ln in lines], dtype=np.int64),
                          np.array([ln.delay for ln in lines], dtype=np.int64),
                          _stack([ln.ptr for ln in lines], dtype=np.int64),
                          _stack([ln.src for ln in lines], dtype=np.int64),
                          np.zeros((max(ln.ring_rows for ln in lines), W, width)),
                          idle.copy(), np.zeros(W, dtype=np.int64), np.zeros((W, width)), idle, lost]
        ops = [p.operator for p in parts]
        op_s = np.zeros((W, max(ops[0].state_size, 1)))
        sen_ms = np.stack([p.sensor_m.initial_state(x_m[w], v_m[w]) for w, p in enumerate(parts)])
        sen_ss = np.stack([p.sensor_s.initial_state(x_s[w], v_s[w]) for w, p in enumerate(parts)])
        self.done = np.full(W, -1, dtype=np.int64)
        self.status = np.zeros(W, dtype=np.int64)
        hold = 1 if parts[0].ch_ms.hold else 0
        head = (engine.mj_step_address(), engine.mj_step_address("mj_step1"), engine.mj_step_address("mj_step2"),
                model._address, data._address, nstep, wr.split,
                wr.xsrc, wr.vsrc, data.ctrl, wr.fsrc, data.qfrc_applied, data.qpos, ix,
                np.ascontiguousarray(wr.fe_gain, dtype=float),
                ops[0].law, _stack([o.params for o in ops]), op_s, _stack3([o.ref for o in ops]),
                measure, _stack([p.sensor_m.params for p in parts]), sen_ms, _noise([p.sensor_m for p in parts]),
                measure, _stack([p.sensor_s.params for p in parts]), sen_ss, _noise([p.sensor_s for p in parts]),
                spec.master.emit, spec.master.act, p_m, s_m, np.zeros((W, n_m)),
                spec.slave.emit, spec.slave.act, p_s, s_s, np.zeros((W, n_s)))
        moment = data.actuator_moment if n_q else np.zeros(0)
        i4 = (data.moment_rownnz, data.moment_rowadr, data.moment_colind) if n_q else (np.zeros(0, np.int32),) * 3
        tail = (spec.packet_ms.summed_mask(d), spec.packet_sm.summed_mask(d), hold,
                np.zeros((W, 4 * d)), np.zeros((W, 4 * d)), np.zeros((W, spec.packet_ms.size(d))),
                np.zeros((W, spec.packet_sm.size(d))), np.zeros((W, d)), np.zeros((W, d)),
                np.zeros((W, d)), np.zeros((W, d)), np.zeros((W, d)), np.zeros((W, d)), np.zeros((W, d)), f_e,
                env_kind, env_par, env_prof, bounds, float(e0.sim.force_bound),
                self.base, self.measured, 0 if all(self.ideal) else 1, self.tab_m, self.tab_s,
                wr.qadr, self.tab_q, moment, *i4, wr.dof_row,
                self.done, self.status, stop_on_first)
        self._args = (*head, *line_args, *tail)
        # compiled on first use (or loaded from the cache), before any loop is timed
        engine.prepare(ops[0].law, measure, spec.master.emit, spec.master.act, spec.slave.emit, spec.slave.act)

    def run_block(self, k0: int, k1: int) -> int:
        """Samples k0 .. k1-1 of every running world (:func:`teleop_mj.core.engine.run_block`)."""
        return engine.run_block(k0, k1, *self._args)

    def samples(self) -> np.ndarray:
        """(W,) samples recorded per world: where it stopped, or the whole run."""
        return np.where(self.done >= 0, self.done, self.steps)

    def _tables(self, w: int, n: int | None = None) -> dict[str, np.ndarray]:
        """World ``w``'s signals the engine writes, views of its first ``n`` samples (None: all) in the trace's
        order: the base signals, ``x_ref`` (the operator's, known before the run), the measured ones (noisy
        sensors), the master's and the slave's coupling signals. (n,) for the 1-DoF scene; a task-space
        vector of MJCF devices is (n, d) (a transposed view)."""
        p, spec, d, wr = self.parts[w], self.spec, self.d, self.wiring
        n = self.base.shape[2] if n is None else n

        def rows(table: np.ndarray, where: slice, vector: bool) -> np.ndarray:
            return table[w, where, :n].T if vector else table[w, where.start, :n]

        out = {name: rows(self.base, slice(j * d, (j + 1) * d), wr.vector) for j, name in enumerate(BASE_SIGNALS)}
        if p.operator.x_ref is not None:
            out["x_ref"] = p.operator.x_ref[..., :n].T if wr.vector else p.operator.x_ref[:n]
        if not self.ideal[w]:
            for j, name in enumerate(MEASURED_SIGNALS):
                out[name] = rows(self.measured, slice(j * d, (j + 1) * d), wr.vector)
        for tab, side in ((self.tab_m, spec.master), (self.tab_s, spec.slave)):
            for name, where in side.signal_layout(d).items():
                out[name] = rows(tab, where, wr.vector and name in side.vector_signals)
        return out

    def _ages(self, w: int) -> dict[str, np.ndarray]:
        """World ``w``'s channel ages (a network line's, drawn before the run), (steps,) each."""
        p = self.parts[w]
        return {f"channel_{tag}_age": line.age for tag, line in (("ms", p.ch_ms), ("sm", p.ch_sm))
                if line.age is not None}

    def series(self, w: int) -> dict[str, np.ndarray]:
        """Every signal of world ``w`` known while it runs: name -> view of the arrays the engine writes (or
        of those drawn before the run), in the trace's order; sample k of each is final once the engine has
        run past k. ``t`` and the derived signals (``CouplingSpec.derive``, the operator's ``derive``, computed
        from the finished trace) are not in it. What a recording streamed during the run reads (the 1-DoF
        scene: (steps,) each)."""
        return {**self._tables(w), **self._ages(w)}

    def result(self, w: int, *, loop_s: float, us_per_step: float, bad_qacc: bool, hook_s: float = 0.0,
               stopped: str | None = None) -> Result:
        """World ``w``'s :class:`Result`: views of the tables (no copy: a diverged run's views keep the whole
        allocation, whose unwritten pages the OS never had to provide), its metrics and stop reason.

        ``stopped``: the caller stopped the run itself after ``done[w]`` samples (the live session's safe
        stop, :mod:`teleop_mj.core.realtime`): it is the reason; the samples run are classified as a
        completed run's, and ``stability_reason`` starts with the stop."""
        p, spec, dt = self.parts[w], self.spec, self.dt
        e = p.experiment
        n = int(self.samples()[w])
        base = self.base
        reason = "completed"
        if stopped is not None:
            reason = stopped
        elif self.done[w] >= 0:
            r = base[w, :, n - 1].reshape(8, self.d)
            reason = f"diverged at t = {(n - 1) * dt:.4f} s (sample {n - 1}): " + _what_left(e, r[0], r[1], r[6], r[7])
        elif bad_qacc:
            reason = "diverged: MuJoCo reported a bad acceleration (mjWARN_BADQACC)"
        t1 = time.perf_counter()
        d, wr = self.d, self.wiring
        signals: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
        signals.update(self._tables(w, n))
        if p.operator.derive is not None:
            signals.update(p.operator.derive(signals))
        if self.tab_q.shape[2]:
            # articulated devices: tau_m/tau_s are the joint torques of the task actuators (J^T tau), the
            # task-space actuator forces are tau_m_task/tau_s_task; q_m/q_s the joint positions
            nm, ns = len(wr.joints_m), len(wr.joints_s)
            q = self.tab_q[w, :, :n]
            signals["tau_m_task"], signals["tau_s_task"] = signals["tau_m"], signals["tau_s"]
            signals["q_m"], signals["q_s"] = q[:nm].T, q[nm:nm + ns].T
            signals["tau_m"], signals["tau_s"] = q[nm + ns:2 * nm + ns].T, q[2 * nm + ns:].T
        if spec.derive is not None:
            signals.update(spec.derive(signals))
        signals.update((name, v[:n]) for name, v in self._ages(w).items())
        metrics = compute_metrics(e, signals, stop_reason="completed" if stopped is not None else reason,
                                  axes=axis_labels(e) if wr.vector else ())
        if stopped is not None:
            metrics["stability_reason"] = f"{stopped}; over the samples run: {metrics['stability_reason']}"
        stable = metrics["stable"]
        if spec.metrics is not None:
            metrics.update(spec.metrics(e, signals))
        metrics["steps"] = n
        metrics["us_per_step"] = us_per_step
        timing = {"loop_s": loop_s, "collect_s": time.perf_counter() - t1, "hook_s": hook_s}
        return Result(experiment=e, signals=signals, metrics=metrics, stable=stable, reason=reason, timing=timing)


def _noise(sensors: list[SideSensor]) -> np.ndarray:
    """(W, 2 d, steps|0): the sides' noise draws; a world without noise gets zeros (its law never reads them)."""
    width = max(s.noise.shape[1] for s in sensors)
    if len(sensors) == 1 and sensors[0].noise.flags.c_contiguous:
        return sensors[0].noise[None]  # one world: a view of its draws
    out = np.zeros((len(sensors), sensors[0].noise.shape[0], width))
    for w, s in enumerate(sensors):
        out[w, :, :s.noise.shape[1]] = s.noise
    return out


class Simulation:
    """Owns every part of one run. ``run()`` may be called once."""

    def __init__(self, experiment: Experiment) -> None:
        self.experiment = e = experiment
        self.steps = e.sim.steps
        self.dt = e.sim.dt
        self.spec = spec = spec_of(e.architecture.type)
        self.coupling = spec
        # Before anything of the run's length is allocated: a run over sim.max_memory_mb, or one that cannot
        # fit in the memory available now, is bad input (exit 2, one line), not a MemoryError (or the OOM
        # killer) minutes into the run.
        self.estimate = resources.check(e, coupling=spec, physical=True)
        self.parts = parts = world_parts(e)  # the config's checks (axes, operator, sensors) before the model
        self.plant = TaskPlant(e) if articulated(e) else Plant(e)
        self.operator, self.sensor_m, self.sensor_s = parts.operator, parts.sensor_m, parts.sensor_s
        self.ch_ms, self.ch_sm = parts.ch_ms, parts.ch_sm
        self._ran = False

    def trace_bytes(self) -> int:
        """Bytes the run's returned arrays take when it completes: 8 per sample and signal
        (:attr:`estimate`'s ``trace_bytes``, :mod:`teleop_mj.core.resources`)."""
        return self.estimate.trace_bytes

    def batch(self) -> Batch:
        """The engine's arrays of this run (a batch of one world), from the parts as they stand now (a caller
        may have replaced a line, the operator or a sensor, as the spec allows). :meth:`run` steps it; the
        real-time loop (:mod:`teleop_mj.core.realtime`) steps it one sample per period."""
        plant = self.plant
        wiring = getattr(plant, "wiring", None)
        index = None
        if wiring is None:
            ix = plant.index
            index = np.array([[ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s, ix.tau_m, ix.tau_s, ix.f_h, ix.f_e]],
                             dtype=np.int64)
        parts = dataclasses.replace(self.parts, operator=self.operator, sensor_m=self.sensor_m, sensor_s=self.sensor_s,
                                    ch_ms=self.ch_ms, ch_sm=self.ch_sm)
        return Batch([parts], self.spec, model=plant.model, data=plant.data, index=index, nstep=plant.nstep,
                     stop_on_first=1, wiring=wiring)

    def run(self, *, on_block: Callable[[int, int, np.ndarray], None] | None = None, block_steps: int = 0,
            progress: Progress | None = None,
            on_start: Callable[[dict[str, np.ndarray]], None] | None = None) -> Result:
        """Simulate to the end (or to divergence).

        Args:
            on_start: optional hook, called once before the first sample as ``on_start(series)``: the run's
                signals as (steps,) views of the arrays the engine writes (:meth:`Batch.series`; sample k of
                each is final once ``on_block`` reported a ``k1 > k``). A recording streamed during the run
                reads its blocks from them (the coupling's signals are not in ``rows``).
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
        paced_only(self.experiment)
        self._ran = True
        steps, plant = self.steps, self.plant
        batch = self.batch()
        done = batch.done
        rows = batch.base[0].T  # what on_block sees: (steps, 8), row k = sample k
        if on_start is not None:
            on_start(batch.series(0))
        every = block_steps if on_block is not None else 0
        hook_s = 0.0
        k = 0
        t0 = time.perf_counter()
        while k < steps:
            k1 = min(steps, (k // CHUNK + 1) * CHUNK)
            if every:
                k1 = min(k1, (k // every + 1) * every)
            k_next = batch.run_block(k, k1)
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
        n = int(batch.samples()[0])
        loop_time = time.perf_counter() - t0
        if progress is not None:
            progress.update(n)
            progress.close()
        return batch.result(0, loop_s=loop_time, us_per_step=loop_time / max(n, 1) * 1e6,
                            bad_qacc=plant.bad_qacc(), hook_s=hook_s)


def paced_only(e: Experiment) -> None:
    """ConfigError unless ``e`` may run unpaced: a live device (``operator.type: udp``) and ``sim.realtime``
    run only through :func:`teleop_mj.core.realtime.run_realtime` (``teleop-mj run``), never silently as
    fast as the machine goes (a sweep, ``compare``, worlds)."""
    if e.operator.type == "udp":
        raise ConfigError("operator.type: udp is a live device: it runs paced and alone (teleop-mj run), "
                          "not in a sweep, compare or worlds")
    if e.sim.realtime:
        raise ConfigError("sim.realtime: a paced run goes through teleop-mj run (core.realtime.run_realtime); "
                          "set it false here")


def _position_bounds(e: Experiment) -> tuple[tuple[float, float], tuple[float, float]]:
    """The open intervals x_m and x_s must stay in [m]: each device's workspace within (-sim.bound, sim.bound)."""
    b = e.sim.bound
    return tuple((max(lo, -b), min(hi, b)) for lo, hi in (e.master.workspace, e.slave.workspace))


def _what_left(e: Experiment, x_m, x_s, tau_m, tau_s) -> str:
    """Which bound the last sample crossed, for the stop reason (called once, after the loop broke); each
    argument is the last sample's (d,) task values (``[i]`` names the axis when d > 1)."""
    x_m, x_s, tau_m, tau_s = (np.atleast_1d(a) for a in (x_m, x_s, tau_m, tau_s))
    d = len(x_m)
    for i in range(d):
        ax = f"[{i}]" if d > 1 else ""
        for side, x, (lo, hi), ws in (("master", x_m[i], _position_bounds(e)[0], e.master.workspace),
                                      ("slave", x_s[i], _position_bounds(e)[1], e.slave.workspace)):
            if not lo < x < hi:
                below = not x > lo  # NaN counts as below ("lo" names a key as well as "hi" would)
                key = f"{side}.workspace" if (lo == ws[0] if below else hi == ws[1]) else "sim.bound"
                return f"x_{side[0]}{ax} = {x:.4g} m left the {side}'s range ({lo:g}, {hi:g}) m ({key})"
        for side, tau in (("m", tau_m[i]), ("s", tau_s[i])):
            if not -e.sim.force_bound < tau < e.sim.force_bound:
                return f"tau_{side}{ax} = {tau:.4g} N left sim.force_bound ({e.sim.force_bound:g} N)"
    return "left its bounds"  # unreachable: the loop broke on one of the above


def simulate(experiment: Experiment) -> Result:
    """Run one experiment to the end (or to divergence) and return its trace and metrics."""
    return Simulation(experiment).run()
