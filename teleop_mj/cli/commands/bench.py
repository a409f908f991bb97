"""``teleop-mj bench``: µs per step of each architecture's full loop next to a bare ``mj_step`` loop.

For every registered architecture, the seed's contact scenario (``configs/base/seed.yaml`` with the
architecture's registry example) is simulated and recorded; the figure is (loop + trace collection +
Rerun recording) / steps. The bare loop runs on the same compiled model: read positions and velocities,
write a PD force, ``mj_step``; it is also timed with MuJoCo's contact detection switched back on, to show
what disabling it (``mjDSBL_CONTACT``, :func:`teleop_mj.core.plant.can_collide`) saves. Then a 60 s
experiment at 1 kHz is simulated and written (trace, metrics, config, recording) and its wall time
reported, with interpreter start-up and imports measured separately in a fresh process.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.errors import ConfigError
from teleop_mj.core.plant import Plant
from teleop_mj.config.shipped import configs_dir

__all__ = ["register", "bare_loop_us", "architecture_us", "experiment_for"]

SEED_BASE = configs_dir() / "base" / "seed.yaml"
MAIN_CONFIG = configs_dir() / "fig03_four_channel_contact_sine.yaml"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="µs per step of each architecture against a bare mj_step loop")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per architecture")
    p.add_argument("--repeat", type=int, default=3, help="repetitions; the best is reported")
    p.add_argument("--only", action="append", default=None, help="benchmark only these architectures")
    p.set_defaults(func=_main)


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
    from teleop_mj.sim import simulate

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


def _startup_s() -> float:
    code = "import teleop_mj.sim, teleop_mj.output.recording, teleop_mj.cli.commands.run, rerun"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - t0


def _main(args: argparse.Namespace) -> int:
    names = args.only or sorted(couplings.registered())
    unknown = [n for n in names if n not in couplings.registered()]
    if unknown:
        raise ConfigError(f"--only: unknown architecture {unknown[0]!r}")
    print(f"teleop-mj bench: seed contact scenario, {args.duration:g} s at 1 kHz, best of {args.repeat}")
    print("loop: the simulation loop with its trace buffers; full: loop + trace collection + .rrd written")
    print(f"{'architecture':<16}{'bare µs/step':>14}{'loop µs/step':>14}{'loop/bare':>11}"
          f"{'full µs/step':>14}{'full/bare':>11}")
    architecture_us(experiment_for(names[0], duration=1.0))  # warm up: imports, Rerun's first stream
    for name in names:
        exp = experiment_for(name, duration=args.duration)
        bares, runs = [], []
        for _ in range(args.repeat):  # interleaved, best of each: robust to other load on the machine
            bares.append(bare_loop_us(exp))
            runs.append(architecture_us(exp))
        bare = min(bares)
        best = min(runs, key=lambda r: r["full_us"])
        flag = "" if best["stable"] else "  (diverged: fewer steps)"
        print(f"{name:<16}{bare:>14.2f}{best['loop_us']:>14.2f}{best['loop_us'] / bare:>11.2f}"
              f"{best['full_us']:>14.2f}{best['full_us'] / bare:>11.2f}{flag}")

    # Contact detection off (the plant's choice: no geom can collide) against on, same model, interleaved.
    exp = experiment_for(names[0], duration=args.duration)
    ons, offs = [], []
    for _ in range(args.repeat):
        ons.append(bare_loop_us(exp, contact=True))
        offs.append(bare_loop_us(exp))
    on, off = min(ons), min(offs)
    print(f"\nbare mj_step loop, contact detection on: {on:.2f} µs/step, off (mjDSBL_CONTACT, as run): "
          f"{off:.2f} µs/step ({(off - on) / on * 100:+.1f} %)")

    from teleop_mj.io.run_dir import write_outputs
    from teleop_mj.sim import simulate

    exp = config.load(MAIN_CONFIG, ["sim.duration=60"])
    best = None
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = simulate(exp)
            write_outputs(Path(tmp) / "out", result)
            wall = time.perf_counter() - t0
        best = wall if best is None else min(best, wall)
    startup = _startup_s()
    print(f"\n60 s experiment at 1 kHz ({MAIN_CONFIG.name}), simulated and written with its recording: "
          f"{best:.3f} s wall")
    print(f"interpreter start-up and imports (fresh process, excluded above): {startup:.3f} s")
    return 0
