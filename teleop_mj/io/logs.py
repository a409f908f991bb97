"""Reading logged signals: CSV, whitespace text with a ``%`` header (the motor logs), and ``trace.npz``.

Every problem with an input file raises :class:`teleop_mj.errors.InputError` with a one-line message that
names the file and, where it applies, the column: unreadable file, missing column, NaN/inf, too few
samples, non-monotonic or non-uniform time.

Formats (chosen by suffix):

* ``.npz``: arrays keyed by signal name, as written by the simulator (``t``, ``x_m``, ...). 1-D arrays only.
* ``.csv``: one header row of comma-separated names, then numbers.
* anything else: whitespace-separated numbers; the header is the first line, with a leading ``%`` stripped
  (``%TIME M_POS M_VEL M_VOLT S_POS S_VEL S_VOLT VOLT_REF``, see ``data/motor_logs/README.md``).

Leading zero rows: the motor logs start with 0.2-0.6 s of rows whose measured columns are exactly 0 (TIME
and VOLT_REF are not). :func:`select_signals` drops the leading rows in which **every selected non-time
column** (position, velocity, acceleration, voltage) is exactly 0.0, i.e. it keeps the data from the first
sample where any of them is non-zero. ``drop_leading_zeros=False`` keeps them.
"""
from __future__ import annotations

import math
import warnings
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teleop_mj.errors import InputError

__all__ = ["SignalTable", "Signals", "read_table", "select_signals", "resolve_columns", "MIN_SAMPLES", "DT_RANGE",
           "MAX_ABS"]

#: Fewest samples :func:`select_signals` accepts by default.
MIN_SAMPLES = 10

#: Sample times [s] :func:`select_signals` accepts by default: outside, the time column is not in seconds
#: (or is corrupt), and the estimators' T_s^3 ... T_s^5 terms would underflow or overflow.
DT_RANGE = (1e-9, 1e6)

#: Largest |value| :func:`select_signals` accepts by default: beyond it squares (variances, RMS) overflow.
MAX_ABS = 1e150

#: ``numpy`` dtype kinds read as numbers (bool, signed and unsigned integers, floats).
_NUMERIC_KINDS = "biuf"


@dataclass(frozen=True)
class SignalTable:
    """Named columns read from one file.

    Attributes:
        source: the file path, for messages.
        columns: name -> (n,) float array; every column has the same length.
        unusable: name -> why it cannot be used (a ``.npz`` array that is not real numbers: text, complex,
            dates); asking for it is an InputError, leaving it unused is fine.
    """

    source: str
    columns: dict[str, np.ndarray]
    unusable: dict[str, str] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.columns)

    def column(self, name: str) -> np.ndarray:
        """Return column ``name``; InputError naming the file, the column and the available names if absent."""
        if name in self.unusable:
            raise InputError(f"{self.source}: column {name!r} is not numeric ({self.unusable[name]})")
        if name not in self.columns:
            raise InputError(f"{self.source}: no column {name!r} (available: {', '.join(self.names)})")
        return self.columns[name]


@dataclass(frozen=True)
class Signals:
    """Selected, validated signals on a uniform time grid.

    Attributes:
        source: file path.
        t: (n,) time [s], strictly increasing and uniform.
        dt: sample time [s] (median of the differences).
        position, velocity, acceleration, voltage: (n,) arrays or None when not selected.
        names: role -> column name actually used (``{"time": "TIME", "position": "M_POS", ...}``).
        dropped_rows: number of leading all-zero rows removed.
    """

    source: str
    t: np.ndarray
    dt: float
    position: np.ndarray | None
    velocity: np.ndarray | None
    acceleration: np.ndarray | None
    voltage: np.ndarray | None
    names: dict[str, str]
    dropped_rows: int


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """1-D real arrays of an ``.npz``, and the 1-D arrays that are not real numbers (name -> dtype)."""
    columns: dict[str, np.ndarray] = {}
    unusable: dict[str, str] = {}
    with path.open("rb") as fh:  # our handle: np.load leaks its own when the archive is corrupt
        if fh.read(4) not in (b"PK\x03\x04", b"PK\x05\x06"):  # np.load would try to unpickle anything else
            raise InputError(f"{path}: cannot read (not an .npz archive: it does not start like a zip file)")
        fh.seek(0)
        with np.load(fh, allow_pickle=False) as data:
            for k in data.files:
                arr = np.asarray(data[k])
                if arr.ndim != 1:
                    continue
                if arr.dtype.kind in _NUMERIC_KINDS:
                    columns[k] = arr
                else:
                    unusable[k] = f"{arr.dtype}, not real numbers"
    return columns, unusable


def _read_text(path: Path, *, delimiter: str | None) -> dict[str, np.ndarray]:
    with path.open("r", encoding="utf-8-sig", errors="strict") as fh:  # -sig: a leading BOM is not a name
        header = fh.readline()
        if not header.strip():
            raise InputError(f"{path}: empty file or empty header line")
        header = header.strip().lstrip("%").strip()
        names = [n.strip() for n in (header.split(delimiter) if delimiter else header.split())]
        if any(not n for n in names) or len(set(names)) != len(names):
            raise InputError(f"{path}: bad header {header!r} (empty or repeated column names)")
        try:
            with warnings.catch_warnings():  # "input contained no data": reported below as too few samples
                warnings.simplefilter("ignore", UserWarning)
                values = np.loadtxt(fh, delimiter=delimiter, ndmin=2, dtype=float)
        except ValueError as exc:  # a non-numeric cell or a ragged row
            raise InputError(f"{path}: cannot parse numbers ({str(exc).splitlines()[0]})") from None
    if values.size == 0:
        values = np.empty((0, len(names)))
    if values.shape[1] != len(names):
        raise InputError(f"{path}: header has {len(names)} columns but rows have {values.shape[1]}")
    return {name: values[:, i].copy() for i, name in enumerate(names)}


def read_table(path: str | Path) -> SignalTable:
    """Read a log file into named columns (format by suffix, see the module docstring).

    Raises:
        InputError: the file is missing or unreadable, or its columns have different lengths.
    """
    p = Path(path)
    unusable: dict[str, str] = {}
    try:
        if p.suffix.lower() == ".npz":
            columns, unusable = _read_npz(p)
        else:
            columns = _read_text(p, delimiter="," if p.suffix.lower() == ".csv" else None)
    except InputError:
        raise
    except (zipfile.BadZipFile, zlib.error) as exc:  # a truncated or corrupt .npz
        raise InputError(f"{p}: cannot read (truncated or corrupt .npz: {str(exc).splitlines()[0]})") from None
    except (OSError, UnicodeDecodeError, ValueError, EOFError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{p}: cannot read ({reason})") from None
    lengths = {len(v) for v in columns.values()}
    if not columns:
        extra = f" ({', '.join(unusable)} are not numbers)" if unusable else ""
        raise InputError(f"{p}: no 1-D numeric columns{extra}")
    if len(lengths) != 1:
        raise InputError(f"{p}: columns have different lengths {sorted(lengths)}")
    return SignalTable(source=str(p), columns={k: np.asarray(v, dtype=float) for k, v in columns.items()},
                       unusable=unusable)


def select_signals(
    table: SignalTable,
    *,
    time: str,
    position: str | None = None,
    velocity: str | None = None,
    acceleration: str | None = None,
    voltage: str | None = None,
    drop_leading_zeros: bool = True,
    min_samples: int = MIN_SAMPLES,
    uniform_rtol: float = 1e-3,
    dt_range: tuple[float, float] = DT_RANGE,
    max_abs: float = MAX_ABS,
) -> Signals:
    """Pick columns by name, drop leading zero rows, and validate.

    Args:
        table: from :func:`read_table`.
        time: name of the time column [s].
        position, velocity, acceleration, voltage: column names, or None to leave a role empty.
        drop_leading_zeros: drop the leading rows where all selected non-time columns are exactly 0.
        min_samples: fewest samples accepted (after dropping).
        uniform_rtol: largest accepted |dt_k - dt| / dt; the estimators assume a fixed sample time.
        dt_range: (lowest, highest) accepted sample time [s] (:data:`DT_RANGE`).
        max_abs: largest accepted |value| of a signal column (:data:`MAX_ABS`).

    Raises:
        InputError: a missing or non-numeric column, NaN/inf, fewer than ``min_samples`` samples,
            non-increasing or non-uniform time, a sample time outside ``dt_range``, a value beyond
            ``max_abs``. The message names the file and the column.
    """
    src = table.source
    roles = {"position": position, "velocity": velocity, "acceleration": acceleration, "voltage": voltage}
    chosen = {role: name for role, name in roles.items() if name is not None}
    if not chosen:
        raise InputError(f"{src}: no signal column selected")
    t = table.column(time)
    data = {role: table.column(name) for role, name in chosen.items()}
    for role, arr in [("time", t), *data.items()]:
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            name = time if role == "time" else chosen[role]
            raise InputError(f"{src}: column {name!r} has NaN/inf at row {int(bad[0])}")
    for role, arr in data.items():
        if arr.size and float(np.max(np.abs(arr))) > max_abs:
            raise InputError(f"{src}: column {chosen[role]!r} has values up to {float(np.max(np.abs(arr))):.3g}, "
                             f"beyond {max_abs:g} (their squares overflow)")
    start = 0
    if drop_leading_zeros and t.size:
        nonzero = np.any(np.column_stack(list(data.values())) != 0.0, axis=1)
        start = int(np.argmax(nonzero)) if np.any(nonzero) else t.size
    t = t[start:]
    data = {role: arr[start:] for role, arr in data.items()}
    if t.size < min_samples:
        extra = f" after dropping {start} leading zero rows" if start else ""
        raise InputError(f"{src}: too few samples ({t.size}{extra}); need at least {min_samples}")
    dts = np.diff(t)
    bad = np.flatnonzero(dts <= 0.0)
    if bad.size:
        i = int(bad[0]) + start
        raise InputError(f"{src}: column {time!r} is not strictly increasing at row {i + 1}")
    dt = float(np.median(dts))
    if not (math.isfinite(dt) and dt_range[0] <= dt <= dt_range[1]):
        raise InputError(f"{src}: column {time!r} gives sample time {dt:.6g} s, outside [{dt_range[0]:g}, "
                         f"{dt_range[1]:g}] s (is it in seconds?)")
    worst = int(np.argmax(np.abs(dts - dt)))
    if abs(dts[worst] - dt) > uniform_rtol * dt:
        raise InputError(
            f"{src}: column {time!r} is not uniformly sampled (step {dts[worst]:.6g} s at row "
            f"{worst + start + 1}, median {dt:.6g} s)"
        )
    if not math.isfinite(dt) or dt <= 0.0:
        raise InputError(f"{src}: column {time!r} gives sample time {dt!r}")
    names = {"time": time, **chosen}
    return Signals(
        source=src,
        t=t,
        dt=dt,
        position=data.get("position"),
        velocity=data.get("velocity"),
        acceleration=data.get("acceleration"),
        voltage=data.get("voltage"),
        names=names,
        dropped_rows=start,
    )


_TIME_NAMES = ("t", "time", "TIME")
_POSITION_NAMES = ("position", "x_m", "M_POS")
#: position column -> its (velocity, acceleration, voltage) companions, used when present in the file.
#: The motor logs' M_VEL/S_VEL are the drive's own estimate, not a true velocity, so they are never a default.
_COMPANIONS: dict[str, tuple[str | None, str | None, str | None]] = {
    "position": ("velocity", "acceleration", "voltage"),
    "x_m": ("v_m", None, None),
    "x_s": ("v_s", None, None),
    "M_POS": (None, None, "M_VOLT"),
    "S_POS": (None, None, "S_VOLT"),
}


def resolve_columns(
    table: SignalTable,
    *,
    time: str | None = None,
    position: str | None = None,
    velocity: str | None = None,
    acceleration: str | None = None,
    voltage: str | None = None,
    need_position: bool = True,
) -> dict[str, str | None]:
    """Fill in column names the user did not give.

    time: first of ``t, time, TIME`` present. position (if ``need_position``): first of
    ``position, x_m, M_POS`` present. velocity/acceleration/voltage: the companions of the position column
    (``position`` -> ``velocity, acceleration, voltage``; ``x_m`` -> ``v_m``; ``M_POS`` -> ``M_VOLT``;
    ``S_POS`` -> ``S_VOLT``), only if present. Names given explicitly are kept as they are (and checked
    first: InputError if absent).

    Raises:
        InputError: a given column is absent, or no time or position column could be found.
    """
    for given in (time, position, velocity, acceleration, voltage):
        if given is not None:
            table.column(given)  # a name the user gave must exist
    names = set(table.names) | set(table.unusable)  # a default found but not numeric is reported as such
    if time is None:
        time = next((n for n in _TIME_NAMES if n in names), None)
        if time is None:
            raise InputError(f"{table.source}: no time column (tried {', '.join(_TIME_NAMES)}); pass --time")
    if position is None and need_position:
        position = next((n for n in _POSITION_NAMES if n in names), None)
        if position is None:
            raise InputError(
                f"{table.source}: no position column (tried {', '.join(_POSITION_NAMES)}); pass --position"
            )
    comp = _COMPANIONS.get(position or "", (None, None, None))

    def pick(given: str | None, default: str | None) -> str | None:
        if given is not None:
            return given
        return default if default in names else None

    return {
        "time": time,
        "position": position,
        "velocity": pick(velocity, comp[0]),
        "acceleration": pick(acceleration, comp[1]),
        "voltage": pick(voltage, comp[2]),
    }
