"""Progress for logs: one plain line every few seconds where stderr is not a terminal.

A terminal gets a live bar (``rich``); a log file, a pipe or a batch job's stderr gets
lines such as ``sweep: 12,000/120,000 episodes done, 10 %, 35 s elapsed, ~5 min left``,
at most one every :data:`INTERVAL` seconds (``AACAS_PROGRESS_INTERVAL`` overrides
it), written as the work advances, and a last one when it is done.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import TextIO

#: Seconds between two progress lines in a log (``AACAS_PROGRESS_INTERVAL`` overrides).
INTERVAL = 5.0


def interval() -> float:
    """The seconds between lines: ``AACAS_PROGRESS_INTERVAL`` if a number >= 0, else 5."""
    raw = os.environ.get("AACAS_PROGRESS_INTERVAL", "")
    try:
        value = float(raw)
    except ValueError:
        return INTERVAL
    return value if math.isfinite(value) and value >= 0 else INTERVAL


def duration(seconds: float) -> str:
    """``35 s``, ``5 min``, ``2.5 h``: a short human duration."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def line(
    label: str,
    done: float,
    total: int,
    elapsed: float,
    unit: str = "episodes",
    fractional: bool = False,
    left: float | None = None,
) -> str:
    """One progress line: counts, percent, elapsed and (once started) the time left.

    ``fractional``: the count is shown to a tenth (``0.4/3 tables``). ``left``: the
    seconds left, if known otherwise (NaN: no estimate yet); by default the elapsed
    time's rate.
    """
    pct = 100.0 * done / total if total else 100.0
    count = f"{done:,.1f}" if fractional else f"{int(round(done)):,}"
    text = f"{label}: {count}/{total:,} {unit} done, {pct:.0f} %, {duration(elapsed)} elapsed"
    if 0 < done < total:
        if left is None:
            left = elapsed * (total - done) / done
        if math.isfinite(left):
            text += f", ~{duration(left)} left"
    return text


class LogProgress:
    """A progress callback ``advance(k)`` that writes a line every ``every`` seconds.

    Args:
        total: units of work in all.
        label: what runs (the sweep's name).
        stream: where the lines go (stderr).
        unit: what is counted (``episodes``, ``cells``, ...).
        fractional: counts may be fractions (a table partly solved); shown to a tenth.
        every: seconds between lines (default: :func:`interval`).
        clock: the time source (seconds; tests give their own).
    """

    def __init__(
        self,
        total: int,
        label: str,
        stream: TextIO,
        every: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        unit: str = "episodes",
        fractional: bool = False,
    ) -> None:
        self.total = total
        self.unit = unit
        self.fractional = fractional
        self.label = label
        self.stream = stream
        self.every = interval() if every is None else every
        self.clock = clock
        self.done: float = 0
        self.start = clock()
        #: When the first unit of work was reported, and how much: the time left is
        #: estimated from the rate since then, so a slow start (a kernel compiling, a
        #: solver starting) does not inflate it.
        self.first: tuple[float, float] | None = None
        self.last = self.start
        self.lines = 0

    def __call__(self, k: float) -> None:
        """``k`` more units done; a line if ``every`` seconds passed since the last."""
        self.done += k
        now = self.clock()
        if self.first is None:
            self.first = now, self.done
        if now - self.last >= self.every and self.done < self.total:
            self.last = now
            self._write(now)

    def finish(self) -> None:
        """The last line (only if any work was done)."""
        if self.done:
            self._write(self.clock())

    def _write(self, now: float) -> None:
        left = math.nan
        if self.first is not None and self.done > self.first[1] and now > self.first[0]:
            rate = (self.done - self.first[1]) / (now - self.first[0])
            left = (self.total - self.done) / rate
        text = line(
            self.label, self.done, self.total, now - self.start, self.unit, self.fractional, left
        )
        self.stream.write(text + "\n")
        self.stream.flush()
        self.lines += 1
