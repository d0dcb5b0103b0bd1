"""A progress bar on a terminal for long runs: one line rewritten in place, silent when piped.

``bgc simulate`` shows how far the simulated time has got, ``bgc sweep`` how many runs are done;
both give a fraction done and a few words, and the bar adds the elapsed time and an estimate of
the time left (elapsed * (1 - done) / done, the estimate of a steady rate).  The line is
redrawn at most ten times a second so that a fast run is not slowed by its terminal.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

#: Characters of the bar itself, and the shortest interval between two redraws (s).
WIDTH = 24
INTERVAL = 0.1


def duration(seconds: float) -> str:
    """``42 s``, ``3 min 05 s`` or ``2 h 10 min``: a duration as a person reads it."""
    if not math.isfinite(seconds):
        return "?"
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def bar_line(done: float, text: str, elapsed: float) -> str:
    """The line for a fraction ``done`` in [0, 1]: bar, percentage, ``text``, elapsed and left."""
    done = min(max(done, 0.0), 1.0)
    filled = int(done * WIDTH)
    left = elapsed * (1.0 - done) / done if done > 0 else math.inf
    tail = "" if done >= 1.0 else f", {duration(left)} left"
    return f"[{'#' * filled}{'.' * (WIDTH - filled)}] {100 * done:3.0f}%  {text}  ({duration(elapsed)}{tail})"


class ProgressBar:
    """A bar on ``stream`` if it is a terminal, else nothing at all; ``close`` ends its line."""

    def __init__(self, stream: TextIO | None = None, clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.shown = self.stream.isatty()
        self.clock = clock
        self.start = clock()
        self.drawn = -math.inf
        self.width = 0

    def update(self, done: float, text: str) -> None:
        """Redraw for the fraction ``done`` (always at 1, else at most every INTERVAL)."""
        if not self.shown:
            return
        now = self.clock()
        if now - self.drawn < INTERVAL and done < 1.0:
            return
        self.drawn = now
        line = bar_line(done, text, now - self.start)
        pad = " " * max(0, self.width - len(line))  # a shorter line must wipe the longer one
        self.width = len(line)
        self.stream.write(f"\r{line}{pad}")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (if anything was drawn), so that what follows starts a line."""
        if self.shown and self.width:
            self.stream.write("\n")
            self.stream.flush()
            self.width = 0
