"""Many worlds in one MuJoCo model: N experiments of one structure stepped together by the engine.

World i is a copy of the single run's scene (master, slave and wall: :func:`teleop_mj.core.plant.build_model`)
attached to one model under the prefix ``g{i // GROUP}/w{i}/`` (:func:`prefix`, :func:`build_model`). The copies share the model's
options (time step, integrator) and nothing else: a world keeps only what MuJoCo integrates (its geoms,
all visual, and its sites go: ``plant.scene_spec(visual=False)``; contact detection stays off), each wall is the upper
limit of its own slave joint with its own ``solref``, and each world is a separate kinematic tree, so
MuJoCo's constraint islands solve each world's wall by itself. One ``mj_step`` steps all of them (more than
:data:`TILE` experiments become several such models, run one after another); the
engine (:func:`teleop_mj.core.engine.run_block`) runs each world's operator, sensors, coupling and channel
from its own rows of the parameter, state and channel arrays.

What the worlds must share (:data:`SHARED`): ``sim.dt``, ``sim.substeps``, ``sim.integrator``,
``sim.duration`` (the model's options and the trace length), ``architecture.type`` and ``operator.type``
(one compiled law each for every world), ``sim.force_bound`` and the loss policy the channel resolves (one
scalar each in the engine). Per world: masses, damping, the wall (position, stiffness, damping, or none),
gains, delays, channel, sensors, seed, operator parameters and bounds.

Each world is the same computation as its single run (:func:`teleop_mj.core.loop.simulate`): the same laws on
the same numbers in the same order, and MuJoCo's per-tree arithmetic: every world is bit-identical to
its single run, at its wall too. Each wall is solved in its own constraint island, and the scene starts
the constraint solver cold (``warmstart`` disabled in ``models/teleop/scene.xml``): a warm start would be
chosen by one cost summed over the whole model, so a world could start its solve elsewhere than in its
own model and end an ulp away, which chaotic runs amplify (``tests/test_worlds.py``). A world that leaves its bounds stops
(its trace ends there, the engine's ``done``/``status``); the others go on unchanged: MuJoCo still steps
it, in its own constraint island.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.core import resources
from teleop_mj.core.couplings import spec_of
from teleop_mj.core.loop import CHUNK, Batch, paced_only, reads_constraint_force, world_parts
from teleop_mj.core.plant import SCENE, _INTEGRATORS, can_collide, scene_spec, set_wall
from teleop_mj.errors import ConfigError

__all__ = ["SHARED", "TILE", "build_model", "world_index", "Worlds", "simulate_worlds",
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
    for e in experiments:
        paced_only(e)
    for key in SHARED:
        ref = _get(first, key)
        for i, e in enumerate(experiments[1:], start=1):
            if _get(e, key) != ref:
                raise ConfigError(f"{key}: worlds of one model must share it ({ref!r} in world 0, "
                                  f"{_get(e, key)!r} in world {i})")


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
    Nothing visual is kept (``scene_spec(visual=False)``).

    Raises:
        ConfigError: the experiments do not share :data:`SHARED`, or MuJoCo refuses a value.
    """
    check_shared(experiments)
    first = experiments[0]
    children = [scene_spec(e, scene=scene, visual=False) for e in experiments]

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
    if reads_constraint_force(model):
        # The engine then reads no sensor, and MuJoCo's jointlimitfrc sensor scans every constraint row of
        # the model: N worlds at their walls cost O(N^2) (measured: 0.2 us per world-step at N = 1000).
        # Sensors are outputs only: the physics is unchanged.
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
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


#: Worlds per MuJoCo model at most: more experiments are stepped as several models of at most TILE worlds,
#: one after another, each with the same engine. Measured (``teleop-mj bench``, pp, 2 s, walls of
#: 100..5000 N/m): 0.51 us per world-step in one model of 100 worlds, 0.60 of 300, 0.76 of 1000: past a
#: few hundred worlds one sample's rows of the laws' arrays and MuJoCo's data no longer fit in a core's L2
#: cache (2 MB here), so every sample re-reads them from memory. Tiles keep each model's sample in cache.
TILE = 128


class Worlds:
    """N experiments of one structure as worlds of MuJoCo models of at most :data:`TILE` worlds each (one
    model when N <= TILE); ``run()`` may be called once.

    Args:
        experiments: the worlds' configs (they must share :data:`SHARED`).
        tile: worlds per model at most (default :data:`TILE`).

    Raises:
        ConfigError: the experiments cannot share a model, one is over ``sim.max_memory_mb``, or all of
            them together cannot fit in the available memory.
    """

    def __init__(self, experiments: Sequence[Experiment], *, tile: int = TILE) -> None:
        self.experiments = list(experiments)
        check_shared(self.experiments)
        if any(e.master.model is not None for e in self.experiments):
            # lockstep sweeps run such points one by one (the process engine) when this refuses
            raise ConfigError("master.model: MJCF devices run one by one, not as worlds of one model (the "
                              "worlds hold the 1-DoF scene)")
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
        #: (first world, model, data, index) of each tile
        self.tiles = []
        tile = max(int(tile), 1)
        for w0 in range(0, self.W, tile):
            members = self.experiments[w0:w0 + tile]
            model = build_model(members)
            data = mujoco.MjData(model)
            mujoco.mj_forward(model, data)  # sensors valid at t = 0
            self.tiles.append((w0, model, data, world_index(model, len(members))))
        #: the first tile's model and data (the only ones when N <= tile)
        self.model, self.data = self.tiles[0][1], self.tiles[0][2]
        self.nstep = first.sim.substeps
        #: wall time of the loop [s] and samples run over all worlds (set by :meth:`run`)
        self.loop_s = 0.0
        self.world_steps = 0
        self._ran = False

    def run(self, *, results: bool = True) -> list[Any]:
        """Simulate every world to the end (or to its divergence); one :class:`teleop_mj.core.loop.Result` per
        world, in order. ``metrics["us_per_step"]`` is the loop's time per world-step (all worlds'
        samples), ``timing["loop_s"]`` the loop's wall time (all tiles'). ``results=False``: run the loop
        only and return nothing (the kernel's benchmark); :attr:`loop_s` and :attr:`world_steps` are set
        either way."""
        if self._ran:
            raise RuntimeError("Worlds run once; build a new one")
        self._ran = True
        runs = []
        steps, loop_s, world_steps = self.steps, 0.0, 0
        for w0, model, data, index in self.tiles:
            batch = Batch(self.parts[w0:w0 + len(index)], self.spec, model=model, data=data, index=index,
                          nstep=self.nstep, stop_on_first=0)
            done = batch.done
            t0 = time.perf_counter()
            k = 0
            while k < steps:
                k1 = min(steps, k + CHUNK)
                k = batch.run_block(k, k1)
                if (done >= 0).all():
                    break
            loop_s += time.perf_counter() - t0
            world_steps += int(batch.samples().sum())
            if results:
                runs.append((batch, data, index))
        self.loop_s, self.world_steps = loop_s, world_steps
        if not results:
            return []
        us = loop_s / max(world_steps, 1) * 1e6
        return [batch.result(w, loop_s=loop_s, us_per_step=us, bad_qacc=_bad_qacc(data, index, w))
                for batch, data, index in runs for w in range(len(index))]


def _bad_qacc(data, index: np.ndarray, w: int) -> bool:
    """True if MuJoCo's last bad-acceleration warning names one of world ``w``'s dofs (``index``: its tile's).
    MuJoCo keeps one warning per model (count and the last dof), so a world that completed is flagged only
    if it was the last of its model to warn; a diverged world is already stopped by its bounds."""
    warn = data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
    return bool(warn.number) and int(warn.lastinfo) in (int(index[w, 2]), int(index[w, 3]))


def simulate_worlds(experiments: Sequence[Experiment]) -> list[Any]:
    """Run N experiments of one structure as worlds of one model; their :class:`teleop_mj.core.loop.Result`, in order."""
    return Worlds(experiments).run()
