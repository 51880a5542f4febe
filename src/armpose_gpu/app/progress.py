"""A one-line progress bar on stderr with the rate and an estimate of the time left."""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar", "end_line"]


class ProgressBar:
    """Call with (done, total); redraws at most every ``interval`` seconds.

    A bar that has drawn but not finished leaves its line open; :func:`end_line`
    closes it, so that an error printed after it stands on its own line. A bar
    called again after it finished (the next camera's library, say) starts a
    new run, timed from when the last one finished.
    """

    _open: list = []  # streams with an unfinished bar line

    def __init__(self, label: str, unit: str, *, file=None, interval: float = 0.2, width: int = 30) -> None:
        self.label = label
        self.unit = unit
        self.file = file or sys.stderr
        self.interval = interval
        self.width = width
        self.start = time.perf_counter()
        self._last = 0.0
        self._finished: float | None = None  # when the last run finished

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self._finished is not None and done < total:
            self.start, self._finished = self._finished, None  # a new run
        if done < total and now - self._last < self.interval:
            return
        self._last = now
        elapsed = max(now - self.start, 1e-9)
        rate = done / elapsed
        left = (total - done) / rate if rate > 0 else float("inf")
        frac = done / total if total else 1.0
        bar = "#" * int(frac * self.width)
        eta = f"{left:5.0f} s left" if done < total else f"done in {elapsed:.1f} s"
        line = f"\r{self.label} [{bar:<{self.width}}] {done}/{total} {self.unit} {rate:7.0f} {self.unit}/s {eta}"
        print(line, end="" if done < total else "\n", file=self.file, flush=True)
        if done < total:
            if self.file not in ProgressBar._open:
                ProgressBar._open.append(self.file)
        else:
            self._finished = now
            if self.file in ProgressBar._open:
                ProgressBar._open.remove(self.file)


def end_line() -> None:
    """End any progress line left open (call before printing an error)."""
    while ProgressBar._open:
        f = ProgressBar._open.pop()
        try:
            print(file=f, flush=True)
        except (OSError, ValueError):
            pass
