"""The terminal progress bar: its line, its estimate of the time left, and its silence off a terminal."""

from __future__ import annotations

import io

from bgc import progress
from bgc.progress import ProgressBar, bar_line, duration


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_durations_read_as_a_person_reads_them():
    assert [duration(s) for s in (0.4, 42, 185, 7800, float("inf"))] == ["0 s", "42 s", "3 min 05 s",
                                                                        "2 h 10 min", "?"]


def test_the_line_shows_the_fraction_and_estimates_the_time_left_from_a_steady_rate():
    # a quarter done in 10 s: 30 s left at the same rate
    line = bar_line(0.25, "t = 0.5 / 2 s", 10.0)
    assert line == "[" + "#" * (progress.WIDTH // 4) + "." * (progress.WIDTH * 3 // 4) + "]  25%  t = 0.5 / 2 s" \
        "  (10 s, 30 s left)"
    assert bar_line(1.0, "done", 61.0).endswith("100%  done  (1 min 01 s)")
    assert "? left" in bar_line(0.0, "starting", 1.0)


def test_redraws_are_throttled_but_the_last_is_always_drawn_and_a_shorter_line_wipes_a_longer():
    now = [0.0]
    stream = _Terminal()
    bar = ProgressBar(stream, clock=lambda: now[0])
    bar.update(0.1, "a long description")
    now[0] = 0.05
    bar.update(0.2, "skipped")  # within 0.1 s of the last redraw
    now[0] = 0.5
    bar.update(1.0, "end")
    bar.close()
    lines = stream.getvalue().split("\r")[1:]
    assert len(lines) == 2 and "skipped" not in stream.getvalue()
    assert len(lines[1]) == len(lines[0]) + 1 and lines[1].endswith(" \n")  # padded over the first, then a newline


def test_off_a_terminal_the_bar_writes_nothing():
    stream = io.StringIO()
    bar = ProgressBar(stream)
    bar.update(0.5, "half")
    bar.close()
    assert stream.getvalue() == "" and not bar.shown
