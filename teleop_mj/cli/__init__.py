"""The ``teleop-mj`` command line.

Each sub-command lives in ``teleop_mj/cli/commands/<name>.py`` and exposes ``register(subparsers)``, which adds
its parser and sets ``func`` to a callable ``(args) -> int``. Exit codes (docs/contract.md): 0 done, 2 bad
config or input (one line naming the key or value, no traceback), 1 anything else; an output that cannot
be written (full disk, ``--out`` in use) is one line too, exit 1. SIGTERM is turned into an exception, so
the command cleans up as on any error (staging folders, locks, sweep workers) and exits 143; Ctrl-C: 130.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import signal
import sys
import threading

from teleop_mj.errors import ConfigError, InputError, LiveError, OutputError, PlottingUnavailable

__all__ = ["main", "COMMANDS", "HELP", "build_parser", "summary_parser"]

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS = (
    "run",
    "validate",
    "bench",
    "regress",
    "estimate",
    "identify",
    "hybrid",
    "compare",
    "sweep",
    "map",
    "zwidth",
    "bench_sweep",
    "plot",
    "gallery",
    "device",
)


#: Each sub-command's one-line help, as its module registers it: ``teleop-mj --help`` lists these without
#: importing any command (all of them pull in scipy, MuJoCo and matplotlib: ~1.5 s). A test checks that
#: this table and the modules agree.
HELP = {
    "run": "run one experiment and write its recording, trace and metrics",
    "validate": "check an experiment config (exit 0 valid, 2 invalid)",
    "bench": "µs per step of each architecture against a bare mj_step loop",
    "regress": "check (or --update) the regression file of every shipped config",
    "estimate": "velocity/acceleration from a logged position: KF, predictor, steady state, RTS, Euler+LPF",
    "identify": "DC-motor gain k and time constant tau from a voltage/position log (LS, RLS, gradient law)",
    "hybrid": "hybrid matrices, transmitted impedance and Llewellyn stability",
    "compare": "run several configs and print a Markdown table of their metrics",
    "sweep": "run a grid of experiments in parallel into a resumable results.csv",
    "map": "draw a stability / metric map of a sweep over two parameters (PNG)",
    "zwidth": "Z-width: the walls (Ke, Be) each architecture renders stably with the arm",
    "bench_sweep": "sweep points/s and us per world-step of both engines, and each engine's full-map time",
    "plot": "PNG figures of a run directory (positions, velocities, forces, ...)",
    "gallery": "render every configs/figNN_*.yaml as the seed's figure NN, with an index",
    "device": "an example live device: replay a trajectory to a udp operator",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's default exits 2 too; keep it one line
        self.exit(2, f"teleop-mj: error: {message}\n")


def _version() -> str:
    from teleop_mj import __version__

    return __version__


def _top() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = _Parser(prog="teleop-mj", description="MuJoCo-backed bilateral teleoperation simulator")
    parser.add_argument("--version", action="version", version=f"teleop-mj {_version()}")
    return parser, parser.add_subparsers(dest="command", required=True, parser_class=_Parser)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every sub-command, or only the module ``only`` (what ``main`` uses: importing
    every command would pull in scipy and matplotlib, ~1 s, on every call)."""
    parser, sub = _top()
    for name in COMMANDS if only is None else (only,):
        importlib.import_module(f"teleop_mj.cli.commands.{name}").register(sub)
    return parser


def summary_parser() -> argparse.ArgumentParser:
    """The top-level parser alone (``--help``, ``--version``, an unknown command): every sub-command is
    listed from :data:`HELP`, none is imported."""
    parser, sub = _top()
    for name in COMMANDS:
        if name in HELP:
            sub.add_parser(name.replace("_", "-"), help=HELP[name], add_help=False)
        else:  # a command not in the table yet: correct, only slower (tests/test_packaging.py flags it)
            importlib.import_module(f"teleop_mj.cli.commands.{name}").register(sub)
    return parser


def _command_module(argv: list[str]) -> str | None:
    """The module of the sub-command named on the command line (``bench-sweep`` -> ``bench_sweep``)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    module = first.replace("-", "_") if first else None
    return module if module in COMMANDS else None


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` runs (a BaseException, like Ctrl-C:
    the handlers that turn a failing sweep point into a row must not swallow it)."""


def _on_sigterm(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not interrupt the clean-up
    raise Terminated


#: Commands that run the compiled engine (the first of them on a machine compiles its kernels).
SIMULATING = ("run", "sweep", "bench", "bench_sweep", "compare", "regress", "gallery", "hybrid")


def _note_first_compile() -> None:
    """Say so on stderr when the kernels are not compiled yet: the first run on a machine waits for them."""
    from teleop_mj import jit

    if not jit.cache_is_warm():
        print(f"teleop-mj: first run of this installation: compiling the simulation kernels (several seconds, "
              f"once; kept in {jit.cache_dir()})", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    module = _command_module(argv)
    args = (build_parser(module) if module is not None else summary_parser()).parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if module in SIMULATING:
            _note_first_compile()
        return int(args.func(args) or 0)
    except (ConfigError, InputError) as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return 2
    except (OutputError, PlottingUnavailable, LiveError) as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"teleop-mj: error: no space left on device{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("teleop-mj: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("teleop-mj: terminated", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
