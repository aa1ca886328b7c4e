"""What a person watching a sweep sees: a live bar on a terminal (rich), plain lines in a log.

On a TTY the bar (points and starts done, running, failed, elapsed, time left) stays at the bottom
and each finished start or point prints above it; anywhere else (a file, a pipe, a test) only the
lines are written, each point's line ending in the same counts as text.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class Counts:
    points: int
    starts: int                 # every start the sweep will have (continuation starts included)
    points_done: int = 0
    starts_done: int = 0        # this run's and those found already solved
    resumed: int = 0            # found already solved: they do not enter the rate
    running: int = 0
    failed: int = 0
    t0: float = field(default_factory=time.perf_counter)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def left(self) -> float | None:
        """Seconds left at this run's rate so far (None before the first start finishes)."""
        solved = self.starts_done - self.resumed
        if solved <= 0:
            return None
        return self.elapsed() / solved * max(0, self.starts - self.starts_done)

    def text(self) -> str:
        left = self.left()
        return (f"points {self.points_done}/{self.points}, starts {self.starts_done}/{self.starts} "
                f"({self.running} running, {self.failed} failed), {_clock(self.elapsed())} elapsed"
                + (f", ~{_clock(left)} left" if left is not None and self.starts_done < self.starts else ""))


def _clock(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class Display:
    """say(line) prints a line; update() redraws the counts; close() ends the bar."""

    def __init__(self, stream, counts: Counts, live: bool | None = None):
        self.stream, self.counts = stream, counts
        self.live = stream.isatty() if live is None else live
        self._bar = None
        if self.live:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            console = Console(file=stream, highlight=False)
            # short texts and a bar that takes what is left: the line fits 80 columns
            self._bar = Progress(TextColumn("starts"), BarColumn(bar_width=None), MofNCompleteColumn(),
                                 TextColumn("{task.fields[detail]}"), TimeElapsedColumn(),
                                 TextColumn("{task.fields[left]}"), console=console,
                                 refresh_per_second=4, transient=False)
            # time left from this run's own rate (rich's estimate would count resumed starts as fast ones)
            self._task = self._bar.add_task("sweep", total=counts.starts, completed=counts.starts_done,
                                            detail=self._detail(), left=self._left())
            self._bar.start()

    def _detail(self) -> str:
        c = self.counts
        return f"· points {c.points_done}/{c.points} · {c.running} running · {c.failed} failed · elapsed"

    def _left(self) -> str:
        left = self.counts.left()
        return f"~{_clock(left)} left" if left is not None and self.counts.starts_done < self.counts.starts else ""

    def say(self, line: str):
        if self._bar is not None:
            self._bar.console.print(line, markup=False, highlight=False, soft_wrap=True)
        else:
            print(line, file=self.stream, flush=True)

    def update(self):
        if self._bar is not None:
            c = self.counts
            self._bar.update(self._task, completed=c.starts_done, total=c.starts, detail=self._detail(),
                             left=self._left())

    def close(self):
        if self._bar is not None:
            self.update()
            self._bar.stop()
            self._bar = None
