"""``teleop-mj run CONFIG [--set KEY=VALUE ...] [--out DIR]``.

Writes ``recording.rrd``, ``trace.npz``, ``metrics.json`` and ``config.yaml`` (resolved) into DIR
(default ``runs/<config name>/``), all or nothing. A diverged run is a result: exit 0, ``stable`` false.
Before simulating: the config, its memory estimate (``sim.max_memory_mb``), DIR (writable, not a file,
not empty text) and the free space for the estimated outputs are checked, and DIR is locked for the run
(a second run into it is refused): :mod:`teleop_mj.io.outputs`.
A run whose loop takes longer than :data:`~teleop_mj.core.progress.RUN_PROGRESS_AFTER` seconds reports its
progress on stderr (:mod:`teleop_mj.core.progress`: a bar on a terminal, a line every 10 % otherwise), unless
``--quiet``.
The run and its files: :func:`teleop_mj.io.run_dir.run_and_write` (the recording streamed during the loop);
:func:`~teleop_mj.io.run_dir.write_outputs` (re-exported here) writes a finished result's.
With ``sim.realtime: true`` the run is paced to wall-clock time (:mod:`teleop_mj.core.realtime`), with the
live device of ``operator.type: udp`` if there is one (:mod:`teleop_mj.io.device_link`: its address on
stderr before the wait for its first packet, the safe stop's message on stderr if it makes one;
docs/live.md); it cannot also stream to a viewer.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from teleop_mj import config
from teleop_mj.errors import ConfigError
from teleop_mj.io.outputs import check_free_space, check_out_dir, claimed, default_out
from teleop_mj.cli.arguments import out_dir_arg
from teleop_mj.io.run_dir import RUN_FILES, run_and_write, write_outputs  # noqa: F401  (re-exported: the names run has always had)

__all__ = ["register", "run_experiment", "write_outputs"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run one experiment and write its recording, trace and metrics")
    p.add_argument("config", help="experiment YAML file, or the name of a shipped config (e.g. "
                   "fig03_four_channel_contact_sine)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (repeatable), e.g. --set channel.delay=400")
    p.add_argument("--out", type=out_dir_arg, default=None, help="output directory (default runs/<config name>/)")
    p.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    p.add_argument("--connect", default=None, metavar="ADDRESS",
                   help="stream the run live to a running Rerun viewer (gRPC address, HOST:PORT or PORT)")
    p.add_argument("--spawn", action="store_true", help="start a Rerun viewer and stream the run live to it "
                   "(needs a display)")
    p.add_argument("--plot", action="store_true",
                   help="also draw the run's PNG figures into the output directory (needs matplotlib)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success (no progress either)")
    p.set_defaults(func=_main)


def run_experiment(path: str | Path, overrides=(), out: Path | None = None, *, rrd: bool = True,
                   connect: str | None = None, spawn: bool = False, after=None, progress: bool = False):
    """Load, check, simulate (streaming live to ``connect``/a spawned viewer if asked) and write one
    experiment; ``after(out)`` runs while DIR is still locked (``--plot``). ``progress``: report the loop's
    progress on stderr once it has run for :data:`~teleop_mj.core.progress.RUN_PROGRESS_AFTER` seconds.

    Raises:
        ConfigError: a bad config, a run over ``sim.max_memory_mb`` or the available memory, or an unusable
            ``out`` (before any work).
        OutputError: ``out`` is in use by another run, or its disk is too full for the estimated outputs.
    """
    from teleop_mj.core.progress import RUN_PROGRESS_AFTER, Progress
    from teleop_mj.core.loop import Simulation

    exp = config.load(path, overrides)
    out = out if out is not None else default_out(exp.name)
    check_out_dir(out)
    address = connect or exp.recording.connect
    if exp.sim.realtime and (address or spawn):
        raise ConfigError("sim.realtime: a paced run cannot also stream to a viewer (--connect, --spawn, "
                          "recording.connect); its recording is written when it ends")
    if (address or spawn) and exp.master.model is not None:
        raise ConfigError("recording.connect: live streaming of MJCF devices is not available yet (write the "
                          "recording with recording.rerun: true and open recording.rrd after the run)")
    sim = Simulation(exp)  # refuses a run over sim.max_memory_mb or the available memory before allocating
    check_free_space(out, sim.estimate.output_bytes(rrd=rrd and exp.recording.rerun))
    with claimed(out):
        if exp.sim.realtime:
            result = _run_paced(sim, quiet=not progress)
            timing = write_outputs(out, result, rrd=rrd, model=sim.plant.model if exp.master.model is not None else None)
            if after is not None:
                after(out)
            return result, out, timing
        live = None
        if address or spawn:
            from teleop_mj.output.recording import LiveStream

            live = LiveStream(address, experiment=exp, x_ref=sim.operator.x_ref, extra=sim.coupling.signal_names,
                              spawn=spawn)
        bar = (Progress(sim.steps, desc=f"run {exp.name}", unit="samples", after=RUN_PROGRESS_AFTER)
               if progress else None)
        try:
            result, timing = run_and_write(out, sim, rrd=rrd, connect=connect, live=live, progress=bar)
        except BaseException:
            if bar is not None:
                bar.close()  # end the bar's line before the error message
            raise
        if after is not None:
            after(out)
    return result, out, timing


def _run_paced(sim, *, quiet: bool):
    """``sim.realtime: true``: the run paced to wall-clock time, with the live device of ``operator.type:
    udp`` if there is one (its address on stderr, then the safe stop's message if it makes one)."""
    from teleop_mj.core.realtime import run_realtime

    exp = sim.experiment
    link = None
    if exp.operator.type == "udp":
        from teleop_mj.io.device_link import DeviceLink

        link = DeviceLink(exp.operator, steps=sim.steps, dt=sim.dt)
        if not quiet:
            host, port = link.address
            print(f"teleop-mj: live device ({exp.operator.mode} mode) on udp {host}:{port}: waiting up to "
                  f"{exp.operator.start_timeout:g} s for its first packet", file=sys.stderr, flush=True)
    try:
        result = run_realtime(sim, exchange=link)
    finally:
        if link is not None:
            link.close()
    if result.metrics.get("safe_stop"):
        print(f"teleop-mj: {result.reason}", file=sys.stderr, flush=True)
    return result


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "n/a"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _main(args: argparse.Namespace) -> int:
    if args.plot:  # fail before the run, not after it
        from teleop_mj.output import plotting

        plotting.require("--plot")
    paths = []
    result, out, timing = run_experiment(args.config, args.overrides, args.out, rrd=not args.no_rrd,
                                         connect=args.connect, spawn=args.spawn, progress=not args.quiet,
                                         after=(lambda d: paths.extend(plotting.plot_run(d))) if args.plot else None)
    if not args.quiet:
        m = result.metrics
        arch = result.experiment.architecture.type
        print(f"{result.experiment.name}: {arch}, {m['steps']} steps, {result.reason}")
        shown = ("contact_force_rmse", "position_rmse", "max_penetration", "contact_samples", "stable",
                 "stability", "stability_reason", "us_per_step")
        for key in shown:
            print(f"  {key:<20} {_fmt(m.get(key))}")
        extra = [k for k in m if k not in shown + ("steps",)]
        for key in extra:
            print(f"  {key:<20} {_fmt(m[key])}")
        print(f"  wrote {out}/ (loop {result.timing['loop_s']:.3f} s, recording {timing.get('rrd_s', 0):.3f} s)")
        if "live_s" in timing:
            print(f"  streamed live to {args.connect or result.experiment.recording.connect or 'the spawned viewer'}"
                  f" (final send {timing['live_s']:.3f} s)")
    if args.plot:
        if not args.quiet:
            print(f"  figures: {', '.join(p.name for p in paths)}")
    return 0
