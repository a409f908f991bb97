"""Many worlds in one MuJoCo model: N experiments of one structure stepped together by the engine.

World i is a copy of the single run's scene (master, slave and wall: :func:`teleop_mj.core.plant.build_model`)
attached to one model under the prefix ``g{i // GROUP}/w{i}/`` (:func:`prefix`, :func:`build_model`). The copies share the model's
options (time step, integrator) and nothing else: every geom is visual only (``contype = conaffinity =
0``, so contact detection stays off, :func:`~teleop_mj.core.plant.can_collide`), each wall is the upper
limit of its own slave joint with its own ``solref``, and each world is a separate kinematic tree, so
MuJoCo's constraint islands solve each world's wall by itself. One ``mj_step`` steps all of them; the
engine (:func:`teleop_mj.core.engine.run_block`) runs each world's operator, sensors, coupling and channel
from its own rows of the parameter, state and channel arrays.

What the worlds must share (:data:`SHARED`): ``sim.dt``, ``sim.substeps``, ``sim.integrator``,
``sim.duration`` (the model's options and the trace length), ``architecture.type`` and ``operator.type``
(one compiled law each for every world), ``sim.force_bound`` and the loss policy the channel resolves (one
scalar each in the engine). Per world: masses, damping, the wall (position, stiffness, damping, or none),
gains, delays, channel, sensors, seed, operator parameters and bounds.

Each world is the same computation as its single run (:func:`teleop_mj.core.loop.simulate`): the same laws on
the same numbers in the same order, and MuJoCo's per-tree arithmetic. Worlds that MuJoCo does not
constrain (a ``spring`` environment, free motion) are therefore bit-identical to their single runs, and so
is a model of one world. Worlds at their walls at the same time agree with their single runs to rounding
(about 1e-14 of a signal's range), not bit for bit: MuJoCo picks the constraint solver's starting point
(``qacc_warmstart`` or ``qacc_smooth``) by one cost summed over the whole model, so a world may start from
the other point than in its own model (``tests/test_worlds.py``). A world that leaves its bounds stops
(its trace ends there, the engine's ``done``/``status``); the others go on unchanged: MuJoCo still steps
it, in its own constraint island.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.core import channel, engine, operator, resources
from teleop_mj.core.couplings import CouplingSpec, spec_of
from teleop_mj.core.metrics import compute_metrics
from teleop_mj.core.plant import SCENE, _INTEGRATORS, can_collide, scene_spec, set_wall
from teleop_mj.core.sensors import SideSensor, measure
from teleop_mj.errors import ConfigError

__all__ = ["SHARED", "WorldParts", "world_parts", "build_model", "world_index", "Worlds", "simulate_worlds",
           "prefix"]

#: Config keys every world of one model must share (dotted paths into the experiment).
SHARED = ("sim.dt", "sim.substeps", "sim.integrator", "sim.duration", "sim.force_bound", "architecture.type",
          "operator.type")


#: Worlds per group: the worlds are attached GROUP at a time into group specs, then the groups into the
#: model (MjSpec.attach costs time in the size of the spec attached to: one flat attach per world took
#: 12 s for 1000 worlds, grouped 0.7 s).
GROUP = 32


def prefix(i: int) -> str:
    """The name prefix of world ``i``'s bodies, joints, actuators and sensors in the combined model."""
    return f"g{i // GROUP}/w{i}/"


def _get(experiment: Experiment, dotted: str) -> Any:
    value: Any = experiment
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


def check_shared(experiments: Sequence[Experiment]) -> None:
    """ConfigError (one line, naming the key) unless the experiments can be worlds of one model."""
    if not experiments:
        raise ConfigError("worlds: at least one experiment is needed")
    first = experiments[0]
    for key in SHARED:
        ref = _get(first, key)
        for i, e in enumerate(experiments[1:], start=1):
            if _get(e, key) != ref:
                raise ConfigError(f"{key}: worlds of one model must share it ({ref!r} in world 0, "
                                  f"{_get(e, key)!r} in world {i})")


@dataclass(frozen=True)
class WorldParts:
    """What one experiment brings to the engine besides the model: the same objects a single run builds
    (:class:`teleop_mj.core.loop.Simulation`), from the same seeded streams, so a world equals its single run.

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
    :class:`WorldParts`): six SeedSequence streams (master sensor, slave sensor, two reserved, the ms and
    the sm line), as the single run spawns them."""
    steps, dt = e.sim.steps, e.sim.dt
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(e.sim.seed).spawn(6)]
    rng_master, rng_slave, _, _, rng_ms, rng_sm = rngs
    spec = spec_of(e.architecture.type)
    both_ideal = e.sensors.master.ideal and e.sensors.slave.ideal
    sm = SideSensor(e.sensors.master, dt=dt, steps=steps, rng=rng_master, both_ideal=both_ideal)
    ss = SideSensor(e.sensors.slave, dt=dt, steps=steps, rng=rng_slave, both_ideal=both_ideal)
    p_m, p_s = (np.ascontiguousarray(p, dtype=float) for p in spec.params(e))
    idle_ms, idle_sm = spec.idle_packets(e)
    d_ms, d_sm = e.channel.delays
    ch_ms = channel.create(e.channel, direction="ms", delay=d_ms, latency=spec.latency, steps=steps, rng=rng_ms,
                           policy=spec.loss_policy)
    ch_sm = channel.create(e.channel, direction="sm", delay=d_sm, latency=spec.latency, steps=steps, rng=rng_sm,
                           policy=spec.loss_policy)
    return WorldParts(e, spec, operator.create(e.operator, dt=dt, steps=steps), sm, ss, p_m, p_s, idle_ms, idle_sm,
                      ch_ms, ch_sm)


# The model options a world's scene sets; the combined model takes them from world 0 (they are shared:
# SHARED's dt, substeps and integrator, the scene's gravity and solver settings).
_OPTIONS = ("timestep", "integrator", "gravity", "wind", "magnetic", "density", "viscosity", "impratio",
            "tolerance", "ls_tolerance", "noslip_tolerance", "ccd_tolerance", "iterations", "ls_iterations",
            "noslip_iterations", "ccd_iterations", "sdf_iterations", "sdf_initpoints", "cone", "jacobian",
            "solver", "disableflags", "enableflags", "disableactuator", "o_margin", "o_solref", "o_solimp",
            "o_friction", "sleep_tolerance")


def build_model(experiments: Sequence[Experiment], *, scene: Path | str = SCENE) -> mujoco.MjModel:
    """Compile one model holding a copy of the scene per experiment (world i under :func:`prefix` ``(i)``).

    The options are the single run's (time step ``dt / substeps``, integrator, no auto-reset, contact
    detection off when nothing can collide); per world: masses, damping, and the wall's range and
    ``solref = (-Ke w, -Be w)`` with the world's own slave ``w = dof_invweight0`` (docs/algorithms.md §0).
    Only world 0 keeps the floor and the light (visual only).

    Raises:
        ConfigError: the experiments do not share :data:`SHARED`, or MuJoCo refuses a value.
    """
    check_shared(experiments)
    first = experiments[0]
    children = [scene_spec(e, scene=scene) for e in experiments]

    def empty() -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        for name in _OPTIONS:  # equal options: attach then reports no conflict
            setattr(spec.option, name, getattr(children[0].option, name))
        return spec

    parent = empty()
    for g0 in range(0, len(children), GROUP):
        group = empty()
        for i in range(g0, min(g0 + GROUP, len(children))):
            child = children[i]
            if i:
                for light in list(child.lights):
                    child.delete(light)
                child.delete(child.geom("floor"))
            group.attach(child, prefix=f"w{i}/", frame=group.worldbody.add_frame())
        parent.attach(group, prefix=f"g{g0 // GROUP}/", frame=parent.worldbody.add_frame())
    parent.option.timestep = first.sim.dt / first.sim.substeps
    parent.option.integrator = _INTEGRATORS[first.sim.integrator]
    parent.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    try:
        model = parent.compile()
    except ValueError as exc:
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"model: MuJoCo cannot compile these worlds ({first_line})") from None
    for i, e in enumerate(experiments):
        env = e.environment
        if env.type == "wall":
            set_wall(model, f"{prefix(i)}x_s", env)
    if not can_collide(model):
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return model


def world_index(model: mujoco.MjModel, n: int) -> np.ndarray:
    """(n, 8) int64: each world's MjData addresses in :data:`teleop_mj.core.engine.INDEX_FIELDS` order."""
    index = np.empty((n, 8), dtype=np.int64)
    for i in range(n):
        p = prefix(i)
        jm, js = model.joint(f"{p}x_m").id, model.joint(f"{p}x_s").id
        index[i] = (model.jnt_qposadr[jm], model.jnt_qposadr[js], model.jnt_dofadr[jm], model.jnt_dofadr[js],
                    model.actuator(f"{p}tau_m").id, model.actuator(f"{p}tau_s").id,
                    model.actuator(f"{p}f_h").id, model.sensor_adr[model.sensor(f"{p}f_e").id])
    return index


def _stack(rows: Sequence[np.ndarray], *, dtype=float, width: int | None = None) -> np.ndarray:
    """(W, width) C-contiguous, rows left-aligned and zero-padded to the widest (or ``width``)."""
    width = max([len(r) for r in rows] + [width or 0, 1])
    out = np.zeros((len(rows), width), dtype=dtype)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


class Worlds:
    """N experiments of one structure as worlds of one MuJoCo model; ``run()`` may be called once.

    Args:
        experiments: the worlds' configs (they must share :data:`SHARED`).

    Raises:
        ConfigError: the experiments cannot share a model, one is over ``sim.max_memory_mb``, or all of
            them together cannot fit in the available memory.
    """

    def __init__(self, experiments: Sequence[Experiment]) -> None:
        self.experiments = list(experiments)
        check_shared(self.experiments)
        first = self.experiments[0]
        self.steps, self.dt, self.W = first.sim.steps, first.sim.dt, len(self.experiments)
        self.spec = spec = spec_of(first.architecture.type)
        total = 0
        for e in self.experiments:
            total += resources.check(e, coupling=spec).run_bytes
        avail = resources.available_memory()
        if avail is not None and total > avail:
            raise ConfigError(f"worlds: {self.W} worlds need ~{total / 2**30:.3g} GiB, only "
                              f"{avail / 2**30:.3g} GiB of memory is available")
        self.parts = [world_parts(e) for e in self.experiments]
        holds = {(p.ch_ms.hold, p.ch_sm.hold) for p in self.parts}
        if len(holds) > 1:
            raise ConfigError("channel.on_loss: worlds of one model must resolve to the same loss policy")
        self.model = build_model(self.experiments)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)  # sensors valid at t = 0
        self.index = world_index(self.model, self.W)
        self.nstep = first.sim.substeps
        #: wall time of the loop [s] and samples run over all worlds (set by :meth:`run`)
        self.loop_s = 0.0
        self.world_steps = 0
        self._ran = False

    def run(self, *, results: bool = True) -> list[Any]:
        """Simulate every world to the end (or to its divergence); one :class:`teleop_mj.core.loop.Result` per
        world, in order. ``metrics["us_per_step"]`` is the loop's time per world-step (all worlds'
        samples), ``timing["loop_s"]`` the loop's wall time (shared). ``results=False``: run the loop only
        and return nothing (the kernel's benchmark); :attr:`loop_s` and :attr:`world_steps` are set
        either way."""
        from teleop_mj.core.loop import CHUNK

        if self._ran:
            raise RuntimeError("Worlds run once; build a new one")
        self._ran = True
        W, steps, spec, parts = self.W, self.steps, self.spec, self.parts
        data, ix = self.data, self.index
        qpos, qvel, sens = data.qpos, data.qvel, data.sensordata
        x_m, x_s = qpos[ix[:, 0]].copy(), qpos[ix[:, 1]].copy()
        v_m, v_s = qvel[ix[:, 2]].copy(), qvel[ix[:, 3]].copy()
        f_e = sens[ix[:, 7]].copy()
        n_sm, n_ss = max(len(spec.master.state), 1), max(len(spec.slave.state), 1)
        p_m, p_s = _stack([p.p_m for p in parts]), _stack([p.p_s for p in parts])
        s_m, s_s = np.zeros((W, n_sm)), np.zeros((W, n_ss))
        if spec.reset is not None:
            for w, p in enumerate(parts):
                spec.reset(p.experiment, p_m[w], p_s[w], s_m[w], s_s[w], np.array([x_m[w], v_m[w], 0.0, 0.0]),
                           np.array([x_s[w], v_s[w], 0.0, f_e[w]]))
        n_m, n_s = len(spec.master.signals), len(spec.slave.signals)
        tab_m, tab_s, base = np.empty((W, n_m, steps)), np.empty((W, n_s, steps)), np.empty((W, 8, steps))
        ideal = [p.sensor_m.ideal and p.sensor_s.ideal for p in parts]
        # one flag for all worlds: a world with ideal sensors records them too, and its Result leaves them out
        measured = np.empty((W, 8, 0 if all(ideal) else steps))
        env_kind = np.zeros(W, dtype=np.int64)
        env_par = np.zeros((W, 3))
        profiles: list[np.ndarray] = []
        bounds = np.empty((W, 4))
        from teleop_mj.core.loop import _position_bounds

        for w, p in enumerate(parts):
            env = p.experiment.environment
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
        # Per line: kind, delay, ptr, src, ring, last, have, rx (rx_s for ms, rx_m for sm), idle, lost. Rows
        # are padded to the widest world: a constant line never reads its schedule, a ring of more than
        # delay + 1 rows delivers the same packets.
        line_args = []
        for tag, width in (("ms", spec.packet_ms.width), ("sm", spec.packet_sm.width)):
            lines = [getattr(p, f"ch_{tag}") for p in parts]
            idle = _stack([getattr(p, f"idle_{tag}") for p in parts], width=width)
            lost = (_stack([ln.lost for ln in lines], dtype=np.uint8) if any(len(ln.lost) for ln in lines)
                    else np.zeros((W, 0), dtype=np.uint8))
            line_args += [np.array([ln.kind for ln in lines], dtype=np.int64),
                          np.array([ln.delay for ln in lines], dtype=np.int64),
                          _stack([ln.ptr for ln in lines], dtype=np.int64),
                          _stack([ln.src for ln in lines], dtype=np.int64),
                          np.zeros((max(ln.ring_rows for ln in lines), W, width)),  # (R, W, P)
                          idle.copy(), np.zeros(W, dtype=np.int64), np.zeros((W, width)), idle, lost]
        ops = [p.operator for p in parts]
        op_s = np.zeros((W, max(ops[0].state_size, 1)))
        noise_m = self._noise([p.sensor_m for p in parts])
        noise_s = self._noise([p.sensor_s for p in parts])
        sen_ms = np.stack([p.sensor_m.initial_state(x_m[w], v_m[w]) for w, p in enumerate(parts)])
        sen_ss = np.stack([p.sensor_s.initial_state(x_s[w], v_s[w]) for w, p in enumerate(parts)])
        meas_m, meas_s = np.zeros((W, 4)), np.zeros((W, 4))
        tx_ms, tx_sm = np.zeros((W, spec.packet_ms.width)), np.zeros((W, spec.packet_sm.width))
        tau_m, tau_s = np.zeros((W, 1)), np.zeros((W, 1))
        sig_m, sig_s = np.zeros((W, n_m)), np.zeros((W, n_s))
        done = np.full(W, -1, dtype=np.int64)
        status = np.zeros(W, dtype=np.int64)
        hold = 1 if parts[0].ch_ms.hold else 0
        head = (engine.mj_step_address(), self.model._address, data._address, self.nstep,
                data.qpos, data.qvel, data.ctrl, data.sensordata, data.qfrc_applied, ix,
                ops[0].law, _stack([o.params for o in ops]), op_s, _stack([o.ref for o in ops]),
                measure, _stack([p.sensor_m.params for p in parts]), sen_ms, noise_m,
                measure, _stack([p.sensor_s.params for p in parts]), sen_ss, noise_s,
                spec.master.emit, spec.master.act, p_m, s_m, sig_m, spec.slave.emit, spec.slave.act, p_s, s_s, sig_s)
        record_measured = 0 if all(ideal) else 1
        tail = (spec.packet_ms.summed_mask(), spec.packet_sm.summed_mask(), hold,
                meas_m, meas_s, tx_ms, tx_sm, tau_m, tau_s, f_e,
                env_kind, env_par, env_prof, bounds, float(self.experiments[0].sim.force_bound),
                base, measured, record_measured, tab_m, tab_s, done, status, 0)
        run_block = engine.run_block
        engine.prepare(ops[0].law, measure, spec.master.emit, spec.master.act, spec.slave.emit, spec.slave.act)
        t0 = time.perf_counter()
        k = 0
        while k < steps:
            k1 = min(steps, k + CHUNK)
            k = run_block(k, k1, *head, *line_args, *tail)
            if (done >= 0).all():
                break
        loop_s = time.perf_counter() - t0
        self.loop_s = loop_s
        n = np.where(done >= 0, done, steps)
        self.world_steps = int(n.sum())
        if not results:
            return []
        return [self._result(w, int(n[w]), done[w] >= 0, base, measured, tab_m, tab_s, ideal[w], loop_s)
                for w in range(W)]

    @staticmethod
    def _noise(sensors: list[SideSensor]) -> np.ndarray:
        """(W, 2, steps|0): the sides' noise draws; a world without noise gets zeros (its law never reads them)."""
        width = max(s.noise.shape[1] for s in sensors)
        out = np.zeros((len(sensors), 2, width))
        for w, s in enumerate(sensors):
            out[w, :, :s.noise.shape[1]] = s.noise
        return out

    def _result(self, w: int, n: int, diverged: bool, base, measured, tab_m, tab_s, ideal: bool, loop_s: float):
        """World ``w``'s :class:`teleop_mj.core.loop.Result`, formed as the single run forms its own."""
        from teleop_mj.core.loop import BASE_SIGNALS, MEASURED_SIGNALS, Result, _what_left

        p, spec, dt = self.parts[w], self.spec, self.dt
        e = p.experiment
        reason = "completed"
        if diverged:
            r = base[w, :, n - 1]
            reason = f"diverged at t = {(n - 1) * dt:.4f} s (sample {n - 1}): " + _what_left(e, r[0], r[1], r[6], r[7])
        elif self._bad_qacc(w):
            reason = "diverged: MuJoCo reported a bad acceleration (mjWARN_BADQACC)"
        signals: dict[str, np.ndarray] = {"t": np.arange(n) * dt}
        for j, name in enumerate(BASE_SIGNALS):
            signals[name] = base[w, j, :n]
        if p.operator.x_ref is not None:
            signals["x_ref"] = p.operator.x_ref[:n]
        if not ideal:
            for j, name in enumerate(MEASURED_SIGNALS):
                signals[name] = measured[w, j, :n]
        for j, name in enumerate(spec.master.signals):
            signals[name] = tab_m[w, j, :n]
        for j, name in enumerate(spec.slave.signals):
            signals[name] = tab_s[w, j, :n]
        if spec.derive is not None:
            signals.update(spec.derive(signals))
        for tag, line in (("ms", p.ch_ms), ("sm", p.ch_sm)):
            if line.age is not None:
                signals[f"channel_{tag}_age"] = line.age[:n]
        t1 = time.perf_counter()
        metrics = compute_metrics(e, signals, stop_reason=reason)
        stable = metrics["stable"]
        if spec.metrics is not None:
            metrics.update(spec.metrics(e, signals))
        metrics["steps"] = n
        metrics["us_per_step"] = loop_s / max(self.world_steps, 1) * 1e6
        timing = {"loop_s": loop_s, "collect_s": time.perf_counter() - t1, "hook_s": 0.0}
        return Result(experiment=e, signals=signals, metrics=metrics, stable=stable, reason=reason, timing=timing)

    def _bad_qacc(self, w: int) -> bool:
        """True if MuJoCo's last bad-acceleration warning names one of world ``w``'s dofs. MuJoCo keeps one
        warning per model (count and the last dof), so a world that completed is flagged only if it was the
        last to warn; a diverged world is already stopped by its bounds."""
        warn = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        return bool(warn.number) and int(warn.lastinfo) in (int(self.index[w, 2]), int(self.index[w, 3]))


def simulate_worlds(experiments: Sequence[Experiment]) -> list[Any]:
    """Run N experiments of one structure as worlds of one model; their :class:`teleop_mj.core.loop.Result`, in order."""
    return Worlds(experiments).run()
