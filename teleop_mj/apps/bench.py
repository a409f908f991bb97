"""The measurements of ``teleop-mj bench`` (issue 14's benchmark), as library functions.

Every figure is the best of several repetitions (interleaved where two figures are compared), so other
jobs on a shared machine raise them less; they are still wall-clock times and are reported with the load
average. The scenario is the seed's contact experiment (``configs/base/seed.yaml``: 1 kHz, a wall at
0.8 m, the human-intention PID on a 0.1 Hz sine) with the architecture's registry example
(:attr:`~teleop_mj.core.couplings.CouplingSpec.example`).

* :func:`bare_loop_us`: the floor, a Python loop on the same compiled model that reads positions and
  velocities through cached views, writes a PD force into ``ctrl`` and calls ``mj_step``.
* :func:`loop_us`: the compiled engine alone (a run without hooks or outputs).
* :func:`run_figures`: one run as ``teleop-mj run`` does it: build (:class:`teleop_mj.core.loop.Simulation`:
  model, operator, sensors, channel), the loop (the compiled engine, the recording streamed through its
  ``on_block`` hook), the collection (signals and metrics), and the run directory written (``trace.npz``,
  ``metrics.json``, ``config.yaml``, ``recording.rrd``: :func:`teleop_mj.io.run_dir.run_and_write`, the
  same call as ``teleop-mj run``), each timed.
* :func:`worlds_figures`: the engine over N worlds (:mod:`teleop_mj.core.worlds`: models of at most
  ``TILE`` worlds), µs per world-step, with the same N as one model and the bare ``mj_step`` of a model.
* :func:`compile_figures`: a fresh process importing the package and running a first experiment, once with
  an empty kernel cache (``NUMBA_CACHE_DIR``: every kernel compiles) and once with the cache it filled.
* :func:`mdof_figures` (issue 16's benchmark): the 3-DoF master driving the 7-DoF slave in a 3-D position
  task (pp, free motion, a circle), the compiled engine against a bare Python loop on the same two-device
  model (read the task state, write a PD force on the task actuators, ``mj_step``). The devices are
  :func:`mdof_devices`: the shipped ``models/devices/phantom3.xml`` and ``panda7.xml`` when they are in the
  tree, else the checkout's test fixtures ``tests/models/arm3.xml`` and ``arm7.xml`` (or any given pair).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any
from pathlib import Path

import mujoco

from teleop_mj import config
from teleop_mj.config.shipped import configs_dir
from teleop_mj.core import couplings
from teleop_mj.core.plant import Plant

__all__ = ["SEED_BASE", "experiment_for", "architectures", "bare_loop_us", "loop_us", "run_figures", "kernel_us",
           "worlds_figures",
           "compile_figures", "load_average", "mdof_devices", "mdof_experiment", "mdof_bare_loop_us", "mdof_figures"]

SEED_BASE = configs_dir() / "base" / "seed.yaml"


def _scenario(name: str, duration: float) -> dict:
    data = config.loading._resolve_extends(SEED_BASE)
    data = config.loading._merge(data, {"architecture": {"type": name}})
    data = config.loading._merge(data, couplings.spec_of(name).example)
    return config.loading._merge(data, {"sim": {"duration": duration}, "name": f"bench_{name}"})


def experiment_for(name: str, *, duration: float) -> config.Experiment:
    """The seed's contact scenario for architecture ``name`` (its registry example applied), ``duration`` s."""
    return config.load_dict(_scenario(name, duration), name=f"bench_{name}")


def architectures() -> list[str]:
    """Every registered architecture (:mod:`teleop_mj.core.couplings`), sorted."""
    return sorted(couplings.registered())


def bare_loop_us(experiment: config.Experiment, *, contact: bool = False) -> float:
    """µs per step of the floor loop on the experiment's model (see the module docstring).

    ``contact=True`` turns MuJoCo's contact detection back on (the plant disables it when no geom can
    collide, :func:`teleop_mj.core.plant.can_collide`), to measure what that saves.
    """
    plant = Plant(experiment)
    m, d = plant.model, plant.data
    if contact:
        m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    ix = plant.index
    ctrl = d.ctrl
    iqm, iqs, idm, ids, itm, its = ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s, ix.tau_m, ix.tau_s
    kp, kd = 100.0, 10.0
    step = mujoco.mj_step
    n = experiment.sim.steps
    qpos_at, qvel_at = d.qpos.item, d.qvel.item  # cached views, read as Python floats
    t0 = time.perf_counter()
    for _ in range(n):
        x_m, x_s, v_m, v_s = qpos_at(iqm), qpos_at(iqs), qvel_at(idm), qvel_at(ids)
        ctrl[itm] = kp * (x_s - x_m) + kd * (v_s - v_m)
        ctrl[its] = kp * (x_m - x_s) + kd * (v_m - v_s)
        step(m, d)
    return (time.perf_counter() - t0) / n * 1e6


def loop_us(experiment: config.Experiment) -> float:
    """µs per step of the compiled engine alone: a run with no hooks and no outputs (its ``loop_s``)."""
    from teleop_mj.core.loop import Simulation

    result = Simulation(experiment).run()
    return result.timing["loop_s"] / max(result.metrics["steps"], 1) * 1e6


def run_figures(experiment: config.Experiment, *, rrd: bool = True) -> dict:
    """One run timed as ``teleop-mj run`` does it (:func:`teleop_mj.io.run_dir.run_and_write`: the
    recording streamed during the loop, the final flush included), in a temporary directory.

    Returns seconds ``build_s`` (the Simulation), ``loop_s`` (the engine, with the recording's hand-over
    per block), ``collect_s`` (signals and metrics), ``files_s`` (trace.npz, metrics.json, config.yaml),
    ``rrd_s`` (recording.rrd's wall time after the loop: the last block, derived signals, metrics,
    blueprint, the final flush), ``full_s`` (all of it, staging and the directory's rename included);
    ``steps`` run; ``completed`` (False: the run diverged, its figures are over fewer steps).
    """
    from teleop_mj.io.run_dir import run_and_write
    from teleop_mj.core.loop import Simulation

    with tempfile.TemporaryDirectory(prefix="teleop-mj-bench-") as tmp:
        t0 = time.perf_counter()
        sim = Simulation(experiment)
        t1 = time.perf_counter()
        result, written = run_and_write(Path(tmp) / "out", sim, rrd=rrd)
        t2 = time.perf_counter()
    return {"build_s": t1 - t0, "loop_s": result.timing["loop_s"], "collect_s": result.timing["collect_s"],
            "files_s": written.get("files_s", 0.0), "rrd_s": written.get("rrd_s", 0.0), "full_s": t2 - t0,
            "steps": result.metrics["steps"], "completed": result.reason == "completed"}


def _worlds_experiments(name: str, n: int, duration: float) -> list[config.Experiment]:
    """``n`` seed contact scenarios of ``name`` whose walls' stiffness spans 100 .. 5000 N/m."""
    data = _scenario(name, duration)
    return [config.load_dict(config.loading._merge(data, {"environment": {
        "stiffness": 100.0 + 4900.0 * i / max(n - 1, 1)}}), name=f"bench_{name}_{i}") for i in range(n)]


def kernel_us(exps: list, *, repeat: int, tile: int | None = None) -> tuple[float, float, int, Any]:
    """The engine over ``exps`` as :class:`teleop_mj.core.worlds.Worlds` (models of at most ``tile`` worlds;
    default ``TILE``), the loop without results, best of ``repeat``, each a new build: (µs per world-step,
    best build [s], worlds that ran to the end, the last ``Worlds``)."""
    from teleop_mj.core.worlds import TILE, Worlds

    best, build, completed, w = float("inf"), float("inf"), 0, None
    for _ in range(max(repeat, 1)):
        t0 = time.perf_counter()
        w = Worlds(exps, tile=TILE if tile is None else tile)
        build = min(build, time.perf_counter() - t0)
        w.run(results=False)
        best = min(best, w.loop_s / max(w.world_steps, 1) * 1e6)
        completed = w.world_steps // exps[0].sim.steps
    return best, build, completed, w


def worlds_figures(name: str = "pp", *, n: int = 1000, duration: float = 2.0, repeat: int = 3,
                   one_model: bool = True) -> dict:
    """The engine over ``n`` worlds (best of ``repeat``), as :class:`teleop_mj.core.worlds.Worlds` runs them
    (models of at most :data:`~teleop_mj.core.worlds.TILE` worlds), and the bare ``mj_step`` of one such model.

    Returns ``us_per_world_step`` (loop time over all worlds' samples), ``build_s`` (best build of the
    worlds: configs excluded), ``bare_us_per_world_step`` (a Python loop of ``mj_step`` on the first model
    from its initial state with no forces: the physics of free motion, no contact, per world of that
    model), ``completed`` worlds, ``tile`` (worlds of the first model); with ``one_model`` (and n > tile)
    also ``one_model_us`` (the same n worlds as one model, best of ``repeat``), else None.
    """
    from teleop_mj.core.worlds import TILE

    exps = _worlds_experiments(name, n, duration)

    best, build, completed, w = kernel_us(exps, repeat=repeat, tile=TILE)
    one = kernel_us(exps, repeat=repeat, tile=n)[0] if one_model and n > TILE else None
    model, tile = w.model, len(w.tiles[0][3])
    data = mujoco.MjData(model)
    steps = max(10, min(exps[0].sim.steps, 2000))
    bare = float("inf")
    for _ in range(repeat):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        bare = min(bare, (time.perf_counter() - t0) / (steps * tile) * 1e6)
    return {"us_per_world_step": best, "build_s": build, "bare_us_per_world_step": bare, "completed": completed,
            "worlds": n, "steps": exps[0].sim.steps, "tile": tile, "one_model_us": one}


_CHILD = """
import json, time
t0 = time.perf_counter()
import teleop_mj.core.loop
from teleop_mj.apps.bench import experiment_for
t1 = time.perf_counter()
teleop_mj.core.loop.simulate(experiment_for("pp", duration=0.05))
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_run_s": t2 - t1}))
"""


def _child(cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    package_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([package_root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench: the compile-time probe failed ({last})")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_s"] = wall
    return out


def compile_figures() -> dict:
    """First-run compile time: a fresh process imports ``teleop_mj.core.loop`` (which compiles or loads every
    kernel) and simulates 0.05 s of ``pp``, first with an empty ``NUMBA_CACHE_DIR`` (``cold``), then with
    the cache that run filled (``warm``). Each is ``{"import_s", "first_run_s", "process_s"}`` [s]
    (``process_s``: the whole process, interpreter start-up included)."""
    with tempfile.TemporaryDirectory(prefix="teleop-mj-numba-") as cache:
        cold = _child(cache)
        warm = _child(cache)
    return {"cold": cold, "warm": warm}


def mdof_devices() -> tuple[Path, Path]:
    """(master, slave) MJCF of the multi-DoF benchmark: the shipped 3-DoF and 7-DoF devices if present, else
    the checkout's fixtures (site ``ee`` on both)."""
    from teleop_mj.config.shipped import models_dir

    shipped = models_dir() / "devices"
    if (shipped / "phantom3.xml").is_file() and (shipped / "panda7.xml").is_file():
        return shipped / "phantom3.xml", shipped / "panda7.xml"
    fixtures = Path(__file__).resolve().parents[2] / "tests" / "models"
    return fixtures / "arm3.xml", fixtures / "arm7.xml"


def mdof_experiment(*, duration: float, master: Path | str | None = None, slave: Path | str | None = None,
                    end_effector: str = "ee") -> config.Experiment:
    """The multi-DoF scenario: pp with stiff local loops, a 3-D position task, the operator's PID on a 2 cm
    circle in the x-y plane at 0.5 Hz, free motion, 1 kHz."""
    dm, ds = mdof_devices()
    circle = [{"type": "sine", "amplitude": 0.02, "frequency": 0.5, "phase": 1.5707963267948966, "offset": -0.02},
              {"type": "sine", "amplitude": 0.02, "frequency": 0.5}, {"type": "constant", "value": 0.0}]
    return config.load_dict({
        "name": "bench_mdof", "sim": {"duration": duration}, "environment": {"type": "none"},
        "architecture": {"type": "pp", "b_m": 2.0, "k_m": 200.0, "b_s": 40.0, "k_s": 1500.0},
        "master": {"model": str(master or dm), "end_effector": end_effector},
        "slave": {"model": str(slave or ds), "end_effector": end_effector},
        "operator": {"type": "pid", "kp": 100.0, "ki": 0.0, "kd": 2.0, "reference": circle}}, name="bench_mdof")


def mdof_bare_loop_us(experiment: config.Experiment) -> float:
    """µs per step of the floor loop on the experiment's two-device model: read the task positions and
    velocities (MuJoCo's ``actuator_length``/``actuator_velocity`` of the task actuators), write a PD force
    on each side's task actuators, ``mj_step``."""
    from teleop_mj.core.task_space import TaskPlant

    plant = TaskPlant(experiment)
    m, d = plant.model, plant.data
    ix = plant.wiring.index[0]
    am, a_s = ix[4].copy(), ix[5].copy()
    length, velocity, ctrl = d.actuator_length, d.actuator_velocity, d.ctrl
    kp, kd = 100.0, 10.0
    step = mujoco.mj_step
    n = experiment.sim.steps
    t0 = time.perf_counter()
    for _ in range(n):
        e = length[a_s] - length[am]
        de = velocity[a_s] - velocity[am]
        ctrl[am] = kp * e + kd * de
        ctrl[a_s] = -kp * e - kd * de
        step(m, d)
    return (time.perf_counter() - t0) / n * 1e6


def mdof_figures(*, duration: float = 5.0, repeat: int = 3, master=None, slave=None) -> dict:
    """Issue 16's benchmark (best of ``repeat``, interleaved): ``bare_us`` (:func:`mdof_bare_loop_us`),
    ``loop_us`` (the compiled engine's loop, µs per step), ``ratio`` = loop / bare (target <= 2), the
    devices' files and joint counts, and whether the run ``completed``."""
    from teleop_mj.core.loop import Simulation

    exp = mdof_experiment(duration=duration, master=master, slave=slave)
    bares, loops, completed = [], [], True
    for _ in range(repeat):
        bares.append(mdof_bare_loop_us(exp))
        result = Simulation(exp).run()
        loops.append(result.timing["loop_s"] / result.metrics["steps"] * 1e6)
        completed = completed and result.reason == "completed"
    bare, loop = min(bares), min(loops)
    return {"bare_us": bare, "loop_us": loop, "ratio": loop / bare, "master": Path(exp.master.model).name,
            "slave": Path(exp.slave.model).name, "joints_m": result.signals["q_m"].shape[1],
            "joints_s": result.signals["q_s"].shape[1], "position_rmse": result.metrics["position_rmse"],
            "completed": completed, "steps": result.metrics["steps"]}


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, or "n/a"."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"
