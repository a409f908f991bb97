"""Progress of long work on stderr: a bar on a terminal, a line every 10 % otherwise.

One rule for every command that reports progress (``run``, ``sweep``), silenced by their ``--quiet``:

* on a terminal, a bar that redraws itself (tqdm when installed, else a plain one-line bar);
* otherwise (a log file, a pipe, CI), one line each time another 10 % is done, so a log gets at most
  ten lines per task and no carriage returns.

``after`` delays the first output by that many seconds of wall time: a simulation shows progress only when
it runs longer than that (a short run prints nothing), a sweep from the start (``after=0``). The owner calls
:meth:`Progress.update` with the count done so far, as often as it likes; a call costs a clock read, so the
simulation loop calls it once per block of samples, never per sample.
"""
from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "RUN_PROGRESS_AFTER"]

#: Seconds of wall time after which a simulation run starts showing its progress.
RUN_PROGRESS_AFTER = 2.0


class Progress:
    """Progress of ``total`` units of work on ``stream``.

    Args:
        total: units to do (samples, points); > 0.
        desc: what is being done, first word of each line (e.g. ``run fig03``).
        unit: the unit's name (``samples``, ``pt``).
        initial: units already done before this invocation (a resumed sweep).
        after: seconds of wall time before the first output (0: at once).
        stream: where to write (default ``sys.stderr``, looked up when created).
        bar: draw a bar (True) or write 10 % lines (False); default: a bar iff ``stream`` is a terminal.
    """

    def __init__(self, total: int, *, desc: str, unit: str, initial: int = 0, after: float = 0.0,
                 stream: TextIO | None = None, bar: bool | None = None) -> None:
        self.total = max(int(total), 1)
        self.desc, self.unit = desc, unit
        self.stream = stream if stream is not None else sys.stderr
        if bar is None:
            isatty = getattr(self.stream, "isatty", None)
            bar = bool(isatty and isatty())
        self.bar = bar
        self.after = float(after)
        self.initial = self.done = int(initial)
        self.lines = 0  # 10 % lines written (not in bar mode)
        self._t0 = time.perf_counter()
        self._shown = False
        self._next_tenth = (10 * self.done) // self.total + 1  # the next 10 % step a line is due at
        self._tqdm = None
        self._drawn = 0.0  # time of the last plain-bar redraw
        if self.after <= 0.0:
            self._show()

    def update(self, done: int) -> None:
        """``done`` units are finished (absolute count, not an increment)."""
        self.done = done = min(int(done), self.total)
        if not self._shown:
            if time.perf_counter() - self._t0 < self.after:
                return
            self._show()
        if self.bar:
            self._draw()
        else:
            tenth = (10 * done) // self.total
            if tenth >= self._next_tenth:  # one line per 10 % step crossed, with the exact percentage
                self._next_tenth = tenth + 1
                self._line((100 * done) // self.total)

    def close(self) -> None:
        """Finish the output: the bar ends on its own line; nothing is written if nothing was shown."""
        if not self._shown:
            return
        if self._tqdm is not None:
            self._tqdm.close()
        elif self.bar:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()
        self._shown = False

    # ----------------------------------------------------------------------------------------------------

    def _show(self) -> None:
        self._shown = True
        if self.bar:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._tqdm = tqdm(total=self.total, initial=self.done, unit=self.unit, desc=self.desc,
                                  file=self.stream, dynamic_ncols=True, unit_scale=self.unit == "samples")

    def _eta(self) -> str:
        elapsed = time.perf_counter() - self._t0
        fresh = self.done - self.initial
        if fresh <= 0:
            return f"{elapsed:.1f} s"
        left = elapsed / fresh * (self.total - self.done)
        return f"{elapsed:.1f} s, ~{left:.1f} s left"

    def _line(self, percent: int) -> None:
        self.lines += 1
        self.stream.write(f"{self.desc}: {percent:3d} % ({self.done}/{self.total} {self.unit}, {self._eta()})\n")
        self.stream.flush()

    def _draw(self, force: bool = False) -> None:
        if self._tqdm is not None:
            self._tqdm.update(self.done - self._tqdm.n)  # redraws at most every mininterval (0.1 s)
            return
        now = time.perf_counter()
        if not force and now - self._drawn < 0.1 and self.done < self.total:
            return
        self._drawn = now
        frac = self.done / self.total
        filled = int(30 * frac)
        self.stream.write(f"\r{self.desc}: [{'#' * filled}{'.' * (30 - filled)}] {100 * frac:5.1f} % ({self._eta()})")
        self.stream.flush()
