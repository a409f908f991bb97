"""``teleop-mj bench``: µs per step of each architecture's full loop next to a bare ``mj_step`` loop.

For every registered architecture, the seed's contact scenario (``configs/base/seed.yaml`` with the
architecture's registry example) is simulated and recorded; the figure is (loop + trace collection +
Rerun recording) / steps. The bare loop runs on the same compiled model: read positions and velocities,
write a PD force, ``mj_step``; it is also timed with MuJoCo's contact detection switched back on, to show
what disabling it (``mjDSBL_CONTACT``, :func:`teleop_mj.core.plant.can_collide`) saves. Then a 60 s
experiment at 1 kHz is simulated and written (trace, metrics, config, recording) and its wall time
reported, with interpreter start-up and imports measured separately in a fresh process. The measurements
are library code (:mod:`teleop_mj.apps.bench`); this module parses and prints.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from teleop_mj import config
from teleop_mj.core import couplings
from teleop_mj.apps.bench import (  # noqa: F401  (re-exported: the names bench has always had)
    MAIN_CONFIG, SEED_BASE, architecture_us, bare_loop_us, experiment_for)
from teleop_mj.errors import ConfigError

__all__ = ["register", "bare_loop_us", "architecture_us", "experiment_for"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="µs per step of each architecture against a bare mj_step loop")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per architecture")
    p.add_argument("--repeat", type=int, default=3, help="repetitions; the best is reported")
    p.add_argument("--only", action="append", default=None, help="benchmark only these architectures")
    p.set_defaults(func=_main)


def _startup_s() -> float:
    code = "import teleop_mj.core.loop, teleop_mj.output.recording, teleop_mj.cli.commands.run, rerun"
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
    from teleop_mj.core.loop import simulate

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
