"""The ``teleop-mj`` command line.

Each sub-command lives in ``teleop_mj/commands/<name>.py`` and exposes ``register(subparsers)``, which adds
its parser and sets ``func`` to a callable ``(args) -> int``. Exit codes (docs/CONTRACT): 0 done, 2 bad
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

from teleop_mj.errors import ConfigError, InputError, OutputError

__all__ = ["main", "COMMANDS"]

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
    "bench_sweep",
    "plot",
    "gallery",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's default exits 2 too; keep it one line
        self.exit(2, f"teleop-mj: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every sub-command, or only the module ``only`` (what ``main`` uses: importing
    every command would pull in scipy and matplotlib, ~1 s, on every call)."""
    parser = _Parser(prog="teleop-mj", description="MuJoCo-backed bilateral teleoperation simulator")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS if only is None else (only,):
        importlib.import_module(f"teleop_mj.commands.{name}").register(sub)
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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_module(argv)).parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, InputError) as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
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



if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
