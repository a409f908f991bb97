"""``teleop-mj bench``: µs per step of each architecture's loop and full run next to a bare ``mj_step`` loop.

For every architecture the compiled engine runs (:func:`teleop_mj.core.couplings.registered`, each with its
registry example on the seed's contact scenario), best of ``--repeat`` interleaved runs:

* ``bare``: a Python loop of ``mj_step`` on the same model with cached views (read state, write ctrl,
  step); ``loop``: the compiled engine alone (no hooks, no outputs); ``full``: what ``teleop-mj run`` does,
  through the same call (build, the loop with the recording streamed through its ``on_block`` hook, signals
  and metrics, the run directory with its recording, the final flush); each as µs/step and as a ratio to
  ``bare``, and where the full run's time goes.
* the engine over ``--worlds`` worlds of ``pp`` in one model (µs per world-step);
* first-run compile time (a fresh process with an empty kernel cache) and the warm start (cache filled);
* the bare loop with MuJoCo's contact detection on and off, and a 60 s experiment written end to end.

The measurements are in
:mod:`teleop_mj.apps.bench`; this module parses, calls and prints. ``--quick``: a smoke run of the same
output (0.5 s runs, one repetition, 20 worlds, no compile probe) for tests.
"""
from __future__ import annotations

import argparse

from teleop_mj import config
from teleop_mj.apps import bench
from teleop_mj.apps.bench import SEED_BASE  # noqa: F401  (bench_sweep's scenario base)
from teleop_mj.config.shipped import configs_dir
from teleop_mj.errors import ConfigError

__all__ = ["register", "SEED_BASE", "TARGET_LOOP", "TARGET_FULL", "TARGET_WORLD_US"]

MAIN_CONFIG = configs_dir() / "fig03_four_channel_contact_sine.yaml"
#: Issue 14's targets: loop / bare, full / bare, and µs per world-step of pp over 1000 worlds.
TARGET_LOOP, TARGET_FULL, TARGET_WORLD_US = 1.3, 1.8, 0.6
#: Issue 16's target: the multi-DoF loop within this factor of a bare Python loop on the same model.
TARGET_MDOF = 2.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="µs per step of each architecture against a bare mj_step loop")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per architecture (default 20)")
    p.add_argument("--repeat", type=int, default=3, help="repetitions; the best is reported (default 3)")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="benchmark only this architecture (repeatable)")
    p.add_argument("--worlds", type=int, default=1000, help="worlds of the many-worlds kernel (default 1000)")
    p.add_argument("--worlds-duration", type=float, default=2.0,
                   help="simulated seconds of each world (default 2)")
    p.add_argument("--quick", action="store_true",
                   help="a fast smoke run: 0.5 s runs, one repetition, 20 worlds of 0.2 s, no compile probe")
    p.add_argument("--mdof-master", default=None, metavar="MJCF",
                   help="master MJCF of the multi-DoF entry (default: models/devices/phantom3.xml if present, "
                        "else tests/models/arm3.xml)")
    p.add_argument("--mdof-slave", default=None, metavar="MJCF",
                   help="slave MJCF of the multi-DoF entry (default: models/devices/panda7.xml if present, "
                        "else tests/models/arm7.xml); both need a site named ee")
    p.set_defaults(func=_main)


def _check(args: argparse.Namespace) -> list[tuple[str, bool]]:
    for key, value, ok in (("--duration", args.duration, args.duration > 0),
                           ("--repeat", args.repeat, args.repeat >= 1),
                           ("--worlds", args.worlds, args.worlds >= 1),
                           ("--worlds-duration", args.worlds_duration, args.worlds_duration > 0)):
        if not ok:
            raise ConfigError(f"{key}: must be {'>= 1' if isinstance(value, int) else '> 0'} (got {value})")
    known = bench.architectures()
    names = args.only or known
    for name in names:
        if name not in known:
            raise ConfigError(f"--only: unknown architecture {name!r} (one of: {', '.join(known)})")
    return list(dict.fromkeys(names))


def _main(args: argparse.Namespace) -> int:
    names = _check(args)
    if args.quick:
        args.duration, args.repeat = min(args.duration, 0.5), 1
        args.worlds, args.worlds_duration = min(args.worlds, 20), min(args.worlds_duration, 0.2)
    print(f"teleop-mj bench: seed contact scenario, {args.duration:g} s at 1 kHz, best of {args.repeat}; "
          f"load average {bench.load_average()} (other jobs on the machine raise every figure)")
    print("bare: Python loop of mj_step on the same model, cached views (read state, write ctrl, step)")
    print("loop: the compiled engine alone; full: what `teleop-mj run` does (build, loop with the recording "
          "streamed, signals and metrics, trace.npz, metrics.json, config.yaml, recording.rrd, its final flush)")
    print(f"{'architecture':<16}{'bare µs/step':>14}{'loop µs/step':>14}{'loop/bare':>11}"
          f"{'full µs/step':>14}{'full/bare':>11}")
    # warm up: the kernels from the cache, Rerun's first stream, the first model compile
    bench.run_figures(bench.experiment_for(names[0], duration=min(args.duration, 0.2)))
    rows = []
    for name in names:
        exp = bench.experiment_for(name, duration=args.duration)
        bares, loops, runs = [], [], []
        for _ in range(args.repeat):  # interleaved, best of each: robust to other load on the machine
            bares.append(bench.bare_loop_us(exp))
            loops.append(bench.loop_us(exp))
            runs.append(bench.run_figures(exp))
        bare = min(bares)
        n = runs[0]["steps"]
        loop = min(loops)
        best = min(runs, key=lambda r: r["full_s"])
        full = best["full_s"] / n * 1e6
        rows.append((name, best, n))
        flag = "" if best["completed"] else "  (diverged: fewer steps)"
        print(f"{name:<16}{bare:>14.2f}{loop:>14.2f}{loop / bare:>11.2f}{full:>14.2f}{full / bare:>11.2f}{flag}")
    if rows:
        print(f"targets (issue 14): loop/bare <= {TARGET_LOOP}, full/bare <= {TARGET_FULL}")
        print("\nwhere the full run's time goes, µs/step (the best full run of each; loop: with the recording "
              "streamed; rrd: the recording after the loop):")
        print(f"{'architecture':<16}{'build':>9}{'loop':>9}{'collect':>9}{'files':>9}{'rrd':>9}{'other':>9}")
        for name, r, n in rows:
            parts = [r["build_s"], r["loop_s"], r["collect_s"], r["files_s"], r["rrd_s"]]
            other = r["full_s"] - sum(parts)
            print(f"{name:<16}" + "".join(f"{x / n * 1e6:>9.2f}" for x in parts + [other]))

    w = bench.worlds_figures("pp", n=args.worlds, duration=args.worlds_duration, repeat=args.repeat)
    one = (f"; as one model of {w['worlds']} worlds: {w['one_model_us']:.3f}" if w["one_model_us"] is not None
           else "")
    print(f"\nkernel over {w['worlds']} worlds of pp ({args.worlds_duration:g} s each, walls of 100..5000 N/m; models "
          f"of at most {w['tile']} worlds, core.worlds.TILE): {w['us_per_world_step']:.3f} µs per world-step "
          f"(target <= {TARGET_WORLD_US}){one}; bare mj_step of a {w['tile']}-world model in free motion: "
          f"{w['bare_us_per_world_step']:.3f} µs per world-step; build {w['build_s']:.2f} s; {w['completed']} of "
          f"{w['worlds']} worlds ran to the end")

    if args.quick:
        print("first run: compile probe skipped (--quick)")
    else:
        c = bench.compile_figures()
        cold, warm = c["cold"], c["warm"]
        print(f"first run (fresh process, empty NUMBA_CACHE_DIR): import with compile {cold['import_s']:.2f} s, "
              f"first 0.05 s run {cold['first_run_s']:.2f} s (process {cold['process_s']:.2f} s); warm (cache "
              f"filled): import {warm['import_s']:.2f} s, first run {warm['first_run_s']:.2f} s "
              f"(process {warm['process_s']:.2f} s)")

    # Contact detection off (the plant's choice: no geom can collide) against on, same model, interleaved.
    exp = bench.experiment_for(names[0], duration=args.duration)
    ons, offs = [], []
    for _ in range(args.repeat):
        ons.append(bench.bare_loop_us(exp, contact=True))
        offs.append(bench.bare_loop_us(exp))
    on, off = min(ons), min(offs)
    print(f"bare mj_step loop, contact detection on: {on:.2f} µs/step, off (mjDSBL_CONTACT, as run): "
          f"{off:.2f} µs/step ({(off - on) / on * 100:+.1f} %)")

    try:
        md = bench.mdof_figures(duration=min(args.duration, 0.5 if args.quick else 5.0), repeat=args.repeat,
                                master=args.mdof_master, slave=args.mdof_slave)
    except ConfigError as exc:  # an install without the devices (the fixtures live in the checkout's tests/)
        print(f"multi-DoF: skipped ({exc})")
    else:
        print(f"multi-DoF ({md['master']}, {md['joints_m']} joints, driving {md['slave']}, {md['joints_s']} joints; "
              f"pp, 3-D position task): bare {md['bare_us']:.2f} µs/step, loop {md['loop_us']:.2f} µs/step, "
              f"loop/bare {md['ratio']:.2f} (target issue 16: <= {TARGET_MDOF:g})"
              + ("" if md["completed"] else " (diverged)"))

    seconds = 1 if args.quick else 60
    main = config.load(MAIN_CONFIG, [f"sim.duration={seconds}"])
    best = min(bench.run_figures(main)["full_s"] for _ in range(args.repeat))
    print(f"{seconds} s experiment at 1 kHz ({MAIN_CONFIG.name}), simulated and written with its recording: "
          f"{best:.3f} s wall (interpreter start-up and imports excluded)")
    print(f"load average after: {bench.load_average()}")
    return 0
