"""Progress of a benchmark run: a bar on a terminal, plain lines anywhere else.

A run into a log file, CI or a cluster job has no terminal to draw a bar on; it gets a line
every ``every_s`` seconds or every ``every_fraction`` of the episodes, whichever comes
first, with what a reader of the log wants: done / total, rate, ETA, errors and collisions
so far.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class _Tally:
    """Errors and collisions of the episodes seen so far."""

    errors = collisions = 0

    def count(self, row: dict[str, Any]) -> None:
        self.errors += row.get("status") != "ok"
        self.collisions += _positive(row.get("collision"))


class ProgressLines(_Tally):
    """``update(row)`` per finished episode; prints a line when one is due."""

    def __init__(self, total: int, stream: TextIO | None = None, every_s: float = 30.0,
                 every_fraction: float = 0.05, clock: Any = time.monotonic) -> None:  # fmt: skip
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.every_s = every_s
        self.step = max(1, int(total * every_fraction))
        self.clock = clock
        self.start = self.last_time = clock()
        self.done = self.last_done = 0

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.count(row)
        now = self.clock()
        if self.done == self.total or self.done - self.last_done >= self.step or now - self.last_time >= self.every_s:
            self.stream.write(self.line(now) + "\n")
            self.stream.flush()
            self.last_time, self.last_done = now, self.done

    def line(self, now: float) -> str:
        elapsed = max(now - self.start, 1e-9)
        rate = self.done / elapsed * 60.0
        eta = (self.total - self.done) / (self.done / elapsed) if self.done else float("nan")
        return (
            f"{self.done}/{self.total} episodes ({100.0 * self.done / self.total:.0f} %), {rate:.1f} per min, "
            f"ETA {_duration(eta)}, {self.errors} errors, {self.collisions} collisions"
        )

    def close(self) -> None:
        pass


class ProgressBar(_Tally):
    """tqdm's bar, with the errors and collisions so far beside the current scenario."""

    def __init__(self, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="episode", file=sys.stderr, dynamic_ncols=True)

    def update(self, row: dict[str, Any]) -> None:
        self.count(row)
        postfix = f"{row['scenario']} / {row['agent']}, {self.errors} errors, {self.collisions} collisions"
        self.bar.set_postfix_str(postfix, refresh=False)
        self.bar.update()

    def close(self) -> None:
        self.bar.close()


def progress(total: int, terminal: bool) -> ProgressBar | ProgressLines:
    """A bar on a terminal, lines elsewhere."""
    return ProgressBar(total) if terminal else ProgressLines(total)


def _positive(value: Any) -> int:
    try:
        return int(float(value) > 0)
    except (TypeError, ValueError):
        return 0


def _duration(seconds: float) -> str:
    if seconds != seconds:  # NaN: nothing done yet
        return "-"
    minutes, secs = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"
