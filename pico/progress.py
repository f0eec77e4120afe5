"""Progress on a long bench: ``[k/N] m:ss ETA m:ss`` before each row, the rows done, the wall
time so far and the time left at the mean pace so far."""

from __future__ import annotations

import time
from collections.abc import Callable


def clock_text(seconds: float) -> str:
    """Wall seconds as ``m:ss`` (``h:mm:ss`` from an hour on)."""
    whole = max(0, round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def sayer(quiet: bool) -> Callable[[str], None]:
    """Where a run's lines go: standard output, flushed, or nowhere when ``quiet``."""

    def say(text: str) -> None:
        if not quiet:
            print(text, flush=True)

    return say


class Progress:
    """The prefix of each row of a bench of ``total`` rows; ``blank`` pads the header."""

    def __init__(self, total: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.total = total
        self.clock = clock
        self.started = clock()
        self.width = len(self._text(total, 3599.0, 3599.0))

    def _text(self, done: int, elapsed: float, left: float) -> str:
        count = f"[{done:>{len(str(self.total))}}/{self.total}]"
        return f"{count} {clock_text(elapsed):>5} ETA {clock_text(left):>5}"

    def prefix(self, done: int) -> str:
        """After ``done`` rows (1 or more): where the bench stands, padded to one width."""
        elapsed = self.clock() - self.started
        left = elapsed / done * (self.total - done) if done else 0.0
        return self._text(done, elapsed, left).ljust(self.width) + " "

    @property
    def blank(self) -> str:
        return " " * (self.width + 1)
