"""Recorded signals for ``operator.type: replay``: read, checked and resampled to the run's time base.

A recording is a run's ``trace.npz`` (arrays keyed by signal name, ``t`` among them) or a CSV whose header
is ``t,<signal>,...`` (comma-separated numbers, one row per sample, ``#`` lines ignored). Every problem is a
:class:`~teleop_mj.errors.ConfigError` naming ``operator.file`` (or ``operator.signal``) and the file,
raised when the config is loaded, before any run starts (docs/algorithms.md §8.1).
"""
from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from teleop_mj.errors import ConfigError

__all__ = ["read_recording", "resample", "check_span", "MAX_RECORDING_BYTES"]

#: The largest recording read [bytes]: a day at 1 kHz of one float64 signal is 0.7 GB; a trace with every
#: signal of an hour at 1 kHz is about 1 GB.
MAX_RECORDING_BYTES = 2 << 30

_KEY = "operator.file"


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{_KEY}: {path.name}: not UTF-8 text (a CSV with a header t,<signal>,...)") from None
    # (file line number, text) of the lines that are neither blank nor comments
    lines = [(n, ln.strip()) for n, ln in enumerate(text.splitlines(), start=1)]
    lines = [(n, ln) for n, ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise ConfigError(f"{_KEY}: {path.name}: empty (a CSV with a header t,<signal>,...)")
    header = [h.strip() for h in lines[0][1].split(",")]
    if len(set(header)) != len(header) or not all(header):
        raise ConfigError(f"{_KEY}: {path.name}: the header has empty or repeated column names ({lines[0][1]!r})")
    rows = []
    for number, line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(header):
            raise ConfigError(f"{_KEY}: {path.name} line {number}: {len(cells)} cells, the header has {len(header)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ConfigError(f"{_KEY}: {path.name} line {number}: not a number ({line!r})") from None
    return header, np.array(rows, dtype=float).reshape(len(rows), len(header))


def _columns(path: Path) -> dict[str, np.ndarray]:
    """name -> array of the file (CSV columns are 1-D; npz arrays as stored)."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ConfigError(f"{_KEY}: {path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{_KEY}: {path}: cannot read ({exc.strerror or exc})") from None
    if not path.is_file():
        raise ConfigError(f"{_KEY}: {path}: not a regular file")
    if size > MAX_RECORDING_BYTES:
        raise ConfigError(f"{_KEY}: {path.name}: {size} bytes, more than {MAX_RECORDING_BYTES}")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: np.asarray(z[k]) for k in z.files}
        except (zipfile.BadZipFile, zlib.error, ValueError, OSError, EOFError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"{_KEY}: {path.name}: not a readable .npz ({first})") from None
    if path.suffix.lower() == ".csv":
        header, table = _csv(path)
        return {h: table[:, j] for j, h in enumerate(header)}
    raise ConfigError(f"{_KEY}: {path.name}: must be a .npz trace or a .csv file (got {path.suffix or 'no suffix'})")


def _vector_columns(columns: dict[str, np.ndarray], signal: str) -> list[str]:
    """CSV columns that would make ``signal`` a vector (``f_h[0]``, ``f_h.1``, ``f_h_x``...)."""
    return [c for c in columns if c != signal and (c.startswith(signal + "[") or c.startswith(signal + ".")
                                                   or c in (f"{signal}_x", f"{signal}_y", f"{signal}_z"))]


def read_recording(path: str | Path, signal: str) -> tuple[np.ndarray, np.ndarray]:
    """The time base and the values of ``signal`` in a recording, checked.

    Args:
        path: the ``.npz`` trace or ``.csv`` file.
        signal: the recorded signal (``f_h`` or ``x_ref``).

    Returns:
        t (n,) [s] strictly increasing, finite; values (n,) float64, finite (the signal's unit).

    Raises:
        ConfigError: missing or unreadable file, no ``t`` or no such signal (the message lists those the
            file has), a signal with more than one column where a scalar is needed, lengths that differ,
            fewer than two samples, a non-finite value, t not strictly increasing.
    """
    path = Path(path)
    columns = _columns(path)
    if "t" not in columns:
        raise ConfigError(f"{_KEY}: {path.name}: no t column (the sample times [s])")
    if signal not in columns:
        vec = _vector_columns(columns, signal)
        if vec:
            raise ConfigError(f"operator.signal: {signal} in {path.name} has {len(vec)} columns ({', '.join(vec)}); "
                              f"the 1-DoF operator needs a scalar")
        have = ", ".join(sorted(c for c in columns if c != "t")) or "none"
        raise ConfigError(f"operator.signal: {path.name} has no {signal} (it has: {have})")
    t, x = np.asarray(columns["t"]), np.asarray(columns[signal])
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if x.ndim != 1:
        raise ConfigError(f"operator.signal: {signal} in {path.name} has shape {x.shape}; the 1-DoF operator "
                          f"needs a scalar per sample")
    if t.ndim != 1:
        raise ConfigError(f"{_KEY}: {path.name}: t has shape {t.shape}, not (n,)")
    if not (np.issubdtype(t.dtype, np.number) and np.issubdtype(x.dtype, np.number)) or np.iscomplexobj(x):
        raise ConfigError(f"{_KEY}: {path.name}: t and {signal} must be real numbers")
    t, x = t.astype(float), x.astype(float)
    if len(t) != len(x):
        raise ConfigError(f"{_KEY}: {path.name}: t has {len(t)} samples, {signal} {len(x)}")
    if len(t) < 2:
        raise ConfigError(f"{_KEY}: {path.name}: fewer than two samples")
    for name, a in (("t", t), (signal, x)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ConfigError(f"{_KEY}: {path.name}: {name} is not finite at sample {bad[0]} ({a[bad[0]]})")
    step = np.diff(t)
    if np.any(step <= 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0])
        raise ConfigError(f"{_KEY}: {path.name}: t is not strictly increasing at sample {i + 1} "
                          f"({t[i]:.9g} then {t[i + 1]:.9g})")
    return t, x


def resample(t: np.ndarray, x: np.ndarray, *, dt: float, steps: int) -> np.ndarray:
    """The recording at the run's samples t_k = k dt, k = 0 .. steps - 1: (steps,) float64.

    Exact when the file's time base is the run's (``t[i] == i * dt`` as the run computes it, for the
    first ``steps`` samples): the values are taken as they are, so a run's own trace replays bit for bit.
    Otherwise linear interpolation between the neighbouring samples.

    Raises:
        ConfigError: the file does not cover the run, [0, (steps - 1) dt] (to within 1e-9 dt).
    """
    check_span(t, dt=dt, steps=steps)
    t_run = np.arange(steps) * dt
    if len(t) >= steps and np.array_equal(t[:steps], t_run):
        return np.ascontiguousarray(x[:steps], dtype=float)
    # the end samples may lie a rounding error outside the file: clip onto its span
    return np.interp(np.clip(t_run, t[0], t[-1]), t, x)


def check_span(t: np.ndarray, *, dt: float, steps: int) -> None:
    """:func:`resample`'s span check alone (config loading: nothing of the run's length allocated)."""
    end = (steps - 1) * dt
    tol = 1e-9 * dt
    if t[0] > tol or t[-1] < end - tol:
        raise ConfigError(f"{_KEY}: the recording spans [{t[0]:.9g}, {t[-1]:.9g}] s, the run [0, {end:.9g}] s "
                          f"(sim.duration): a run longer than its recording is refused (shorten sim.duration)")

