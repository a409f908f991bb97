"""``teleop-mj device FILE --to HOST:PORT [--mode force|state] ...``: an example live device.

Replays a trajectory (a run's ``trace.npz``, or a CSV ``t,f`` / ``t,x[,v]``) to a simulator running a
config with ``operator.type: udp``, one packet per ``--dt`` (:mod:`teleop_mj.apps.device_client`,
docs/live.md), until the simulator's last packet; ``--log`` keeps what was sent and received (npz).
A bad file or option: exit 2; no simulator answered: exit 1.
"""
from __future__ import annotations

import argparse
import math
import sys

from teleop_mj.errors import ConfigError, LiveError

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("device", help="an example live device: replay a trajectory to a udp operator")
    p.add_argument("file", help="trace.npz of a run, or a CSV with a header t,f or t,f_h (force), t,x[,v] or t,x_m[,v_m] (state)")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="the simulator's operator.bind address")
    p.add_argument("--mode", choices=("force", "state"), default="force", help="operator.mode of the simulator")
    p.add_argument("--signal", dest="signals", action="append", default=None, metavar="NAME",
                   help="the trace.npz signal(s) to send (default f_h; state: x_m then v_m)")
    p.add_argument("--dt", type=float, default=0.001, help="send period [s] (default 0.001)")
    p.add_argument("--duration", type=float, default=None, help="send for at most this long [s]")
    p.add_argument("--pause-at", type=float, default=None, metavar="S", help="pause sending when the simulator's time reaches S [s]")
    p.add_argument("--pause-for", type=float, default=0.0, metavar="S", help="... for this long [s]")
    p.add_argument("--stop-at", type=float, default=None, metavar="S", help="stop sending when the simulator's time reaches S [s]")
    p.add_argument("--log", default=None, metavar="FILE.npz", help="write what was sent and received")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from teleop_mj.apps.device_client import load_trajectory, run_client
    from teleop_mj.config.addresses import check_host_port
    from teleop_mj.io.device_link import parse_address

    if not (args.dt > 0 and math.isfinite(args.dt)):
        raise ConfigError(f"--dt: must be a finite number > 0 (got {args.dt})")
    for option, value, low in (("--duration", args.duration, "> 0"), ("--pause-at", args.pause_at, ">= 0"),
                               ("--pause-for", args.pause_for, ">= 0"), ("--stop-at", args.stop_at, ">= 0")):
        if value is not None and not (math.isfinite(value) and (value > 0 if low == "> 0" else value >= 0)):
            raise ConfigError(f"{option}: must be a finite number {low} [s] (got {value})")
    try:
        check_host_port(args.to, what="simulator's", port_zero=False)
    except ValueError as exc:
        raise ConfigError(f"--to: {exc} (got {args.to!r})") from None
    target = parse_address(args.to, key="--to")
    traj = load_trajectory(args.file, mode=args.mode, signals=tuple(args.signals) if args.signals else None)
    log = run_client(target, traj, mode=args.mode, dt=args.dt, duration=args.duration, pause_at=args.pause_at,
                     pause_for=args.pause_for, stop_at=args.stop_at)
    if args.log:
        log.save(args.log)
    if not len(log.recv["k"]):
        raise LiveError(f"--to: no reply from a simulator at {args.to} ({len(log.sent_seq)} packets sent)")
    if not args.quiet:
        print(f"device: sent {len(log.sent_seq)} packets, received {len(log.recv['k'])} replies "
              f"(samples {log.recv['k'][0]}..{log.recv['k'][-1]}), {'ended by the simulator' if log.ended else 'no END'}",
              file=sys.stdout)
    return 0
