"""``results.csv``: the sweep's table, appended row by row, readable after a kill, rewritten sorted at the end.

Columns, in order::

    <grid key 1>, <grid key 2>, ...          the point's parameters (canonical text, floats by repr)
    stable, reason                           run outcome (``true`` only when settled; "completed" or what diverged)
    stability, stability_reason              the class (``settled`` | ``oscillating`` | ``diverged``) and why
                                             (:func:`teleop_mj.core.metrics.classify_stability`)
    contact_force_rmse, position_rmse, max_penetration, contact_samples, steps
                                             the contract metrics, then any architecture metric
                                             (``min_channel_energy``, ``min_tank_m``, ...) in order of appearance
    us_per_step, wall_s                      timing [µs per step of the loop; s for the whole point]
    error                                    empty, or the one-line message of a failed point

Every value is written as text that round-trips exactly (floats by ``repr``); a metric that is None (e.g.
``contact_force_rmse`` with no contact) or absent for this architecture is an empty cell. Each row is a
single line (messages are flattened) and is flushed as soon as it is written, so a killed sweep leaves
complete rows plus at most one truncated last line, which :meth:`ResultsTable.open` drops.

When a row brings a metric the header does not have yet, the file is rewritten with the wider header
(atomically, ``os.replace``). The timing columns are the only ones that differ between two runs of the
same sweep.
"""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any, Iterable

from teleop_mj.apps.sweep.grid import format_value

__all__ = ["ResultsTable", "CONTRACT_METRICS", "TIMING_COLUMNS", "OUTCOME_COLUMNS", "parse_cell"]

OUTCOME_COLUMNS = ("stable", "reason", "stability", "stability_reason")
CONTRACT_METRICS = ("contact_force_rmse", "position_rmse", "max_penetration", "contact_samples", "steps")
TIMING_COLUMNS = ("us_per_step", "wall_s")
_SKIP = set(OUTCOME_COLUMNS) | set(TIMING_COLUMNS)


def parse_cell(text: str) -> Any:
    """Inverse of :func:`~teleop_mj.apps.sweep.grid.format_value` for scalars: int, float, bool, None or str."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class ResultsTable:
    """The rows of one sweep directory's ``results.csv``: ``key -> {column: text}``.

    Args:
        path: the CSV file.
        params: the grid keys (parameter columns), in axis order.
    """

    def __init__(self, path: Path, params: tuple[str, ...]) -> None:
        self.path = Path(path)
        self.params = tuple(params)
        self.metrics: list[str] = list(CONTRACT_METRICS)
        self.rows: dict[tuple[str, ...], dict[str, str]] = {}
        self._fh: io.TextIOWrapper | None = None

    # -- reading ---------------------------------------------------------------------------------------
    @classmethod
    def open(cls, path: Path, params: tuple[str, ...]) -> "ResultsTable":
        """Read an existing table (or start an empty one), dropping a truncated last line.

        Raises:
            ValueError: the file's parameter columns are not ``params`` (another grid).
        """
        table = cls(path, params)
        if not table.path.exists():
            return table
        raw = table.path.read_bytes()
        if raw and not raw.endswith(b"\n"):
            raw = raw[: raw.rfind(b"\n") + 1]  # a row cut by a kill: it will be run again
        reader = csv.reader(io.StringIO(raw.decode("utf-8"), newline=""))
        header = next(reader, None)
        if header is None:
            return table
        n = len(params)
        if tuple(header[:n]) != table.params or header[n:n + 2] != list(OUTCOME_COLUMNS[:2]):
            raise ValueError(f"{path}: its parameter columns are {', '.join(header[:n]) or 'none'}, "
                             f"not {', '.join(params)}")
        k = len(OUTCOME_COLUMNS)
        if header[n:n + k] != list(OUTCOME_COLUMNS):
            # Written before the stability classes: its ``stable`` meant "bounded", so mixing rows would
            # mix two meanings.
            raise ValueError(f"{path}: written by an older teleop-mj (no {', '.join(OUTCOME_COLUMNS[2:])} "
                             f"columns; its stable column meant bounded)")
        table.metrics = [c for c in header[n + k:] if c not in TIMING_COLUMNS and c != "error"]
        for cells in reader:
            if len(cells) != len(header):
                continue  # malformed (should not happen: rows are single lines): run the point again
            row = dict(zip(header, cells))
            table.rows[tuple(cells[:n])] = row
        table._rewrite()  # drop what was cut; the file is now exactly the rows we hold
        return table

    @property
    def columns(self) -> list[str]:
        return [*self.params, *OUTCOME_COLUMNS, *self.metrics, *TIMING_COLUMNS, "error"]

    # -- writing ---------------------------------------------------------------------------------------
    def add(self, key: tuple[str, ...], outcome: dict[str, Any]) -> None:
        """Append one finished point and flush it to disk.

        Args:
            key: the point's canonical values (:func:`~teleop_mj.apps.sweep.grid.point_key`).
            outcome: ``stable``, ``reason``, ``metrics`` (name -> value, with ``stability`` and
                ``stability_reason`` when it ran), ``wall_s``, ``error``.
        """
        metrics = outcome.get("metrics") or {}
        new = [m for m in metrics if m not in self.metrics and m not in _SKIP]
        row = dict(zip(self.params, key))
        row["stable"] = format_value(outcome.get("stable"))
        row["reason"] = _one_line(outcome.get("reason") or "")
        row["stability"] = str(metrics.get("stability") or "")
        row["stability_reason"] = _one_line(metrics.get("stability_reason") or "")
        for name, value in metrics.items():
            if name not in OUTCOME_COLUMNS:
                row[name] = format_value(value)
        row["wall_s"] = format_value(outcome.get("wall_s"))
        row["error"] = _one_line(outcome.get("error") or "")
        self.rows[key] = row
        if new:
            self.metrics.extend(new)
            self._rewrite()
        else:
            self._append(row)

    def _line(self, row: dict[str, str]) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([row.get(c, "") for c in self.columns])
        return buf.getvalue()

    def _append(self, row: dict[str, str]) -> None:
        if self._fh is None:
            fresh = not self.path.exists() or self.path.stat().st_size == 0
            self._fh = open(self.path, "a", encoding="utf-8", newline="")
            if fresh:
                self._fh.write(self._line(dict(zip(self.columns, self.columns))))
        self._fh.write(self._line(row))
        self._fh.flush()

    def _rewrite(self, order: Iterable[tuple[str, ...]] | None = None) -> None:
        self.close()
        keys = list(order) if order is not None else list(self.rows)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(self._line(dict(zip(self.columns, self.columns))))
            for key in keys:
                fh.write(self._line(self.rows[key]))
        os.replace(tmp, self.path)

    def finalize(self, order: list[tuple[str, ...]]) -> None:
        """Rewrite the file in canonical order: the grid's points first (product order), then any row of
        an earlier, larger grid (sorted by key)."""
        wanted = [k for k in order if k in self.rows]
        known = set(wanted)
        rest = sorted(k for k in self.rows if k not in known)
        # Metric columns were added as points finished, so their order depends on which backend ran
        # first; make it canonical too: the contract metrics as they came, the others sorted by name.
        contract = [m for m in self.metrics if m in CONTRACT_METRICS]
        self.metrics = contract + sorted(m for m in self.metrics if m not in CONTRACT_METRICS)
        self._rewrite(wanted + rest)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
