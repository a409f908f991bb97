"""The benchmark's measurements (``teleop-mj bench`` prints them): µs per step of an architecture's full loop
and of a bare ``mj_step`` loop on the same compiled model.

For an architecture, the seed's contact scenario (``configs/base/seed.yaml`` with the architecture's registry
example) is simulated and recorded; the figure is (loop + trace collection + Rerun recording) / steps. The
bare loop reads positions and velocities, writes a PD force and calls ``mj_step``; with ``contact=True`` it
runs with MuJoCo's contact detection switched back on, to show what disabling it (``mjDSBL_CONTACT``,
:func:`teleop_mj.core.plant.can_collide`) saves.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.config.shipped import configs_dir
from teleop_mj.core.plant import Plant

__all__ = ["SEED_BASE", "MAIN_CONFIG", "bare_loop_us", "architecture_us", "experiment_for"]

SEED_BASE = configs_dir() / "base" / "seed.yaml"
MAIN_CONFIG = configs_dir() / "fig03_four_channel_contact_sine.yaml"



def experiment_for(name: str, *, duration: float) -> config.Experiment:
    data = config.loading._resolve_extends(SEED_BASE)
    entry = couplings.registered()[name]
    data = config.loading._merge(data, {"architecture": {"type": name}})
    data = config.loading._merge(data, entry.example)
    data = config.loading._merge(data, {"sim": {"duration": duration}, "name": f"bench_{name}"})
    return config.load_dict(data, name=f"bench_{name}")


def bare_loop_us(experiment: config.Experiment, *, contact: bool = False) -> float:
    """µs per step of the reference loop on the same model (positions, velocities, PD force, mj_step).

    ``contact=True`` turns MuJoCo's contact detection back on (the plant disables it when no geom can
    collide, :func:`teleop_mj.core.plant.can_collide`), to measure what that saves.
    """
    plant = Plant(experiment)
    m, d = plant.model, plant.data
    if contact:
        m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    ix = plant.index
    qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
    iqm, iqs, idm, ids, itm, its = ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s, ix.tau_m, ix.tau_s
    kp, kd = 100.0, 10.0
    step = mujoco.mj_step
    n = experiment.sim.steps
    qpos_at, qvel_at = qpos.item, qvel.item  # Python floats, as the simulator's loop reads them
    t0 = time.perf_counter()
    for _ in range(n):
        x_m, x_s, v_m, v_s = qpos_at(iqm), qpos_at(iqs), qvel_at(idm), qvel_at(ids)
        ctrl[itm] = kp * (x_s - x_m) + kd * (v_s - v_m)
        ctrl[its] = kp * (x_m - x_s) + kd * (v_m - v_s)
        step(m, d)
    return (time.perf_counter() - t0) / n * 1e6


def architecture_us(experiment: config.Experiment) -> dict[str, float]:
    """Full-loop figures of one experiment: loop, collection and recording, per step [µs]."""
    from teleop_mj.output.recording import experiment_properties, write_rrd
    from teleop_mj.core.loop import simulate

    result = simulate(experiment)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_rrd(Path(tmp) / "b.rrd", result.signals, config_yaml=config.to_yaml(experiment),
                  metrics=result.metrics, name=experiment.name, command="bench",
                  properties=experiment_properties(experiment))
        rrd = time.perf_counter() - t0
    n = result.metrics["steps"]
    loop = result.timing["loop_s"] / n * 1e6
    total = (result.timing["loop_s"] + result.timing["collect_s"] + rrd) / n * 1e6
    # "stable" here: ran every step (the per-step figures of a shorter, diverged run are flagged)
    return {"loop_us": loop, "full_us": total, "steps": n, "stable": result.reason == "completed"}
