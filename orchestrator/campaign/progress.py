"""Campaign progress on stderr: a bar on a terminal, a plain line every N cases in a log."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


class CampaignProgress:
    """done / failed / rate / ETA of a campaign.

    On a terminal the bar is redrawn at most 4 times a second; otherwise (a log file, CI) one plain
    line is printed every ``every`` finished cases and at the end.  ``enabled=False`` prints nothing.
    """

    def __init__(self, total: int, skipped: int = 0, enabled: bool = True, every: int = 50,
                 stream: TextIO | None = None) -> None:
        self.total, self.skipped, self.enabled, self.every = total, skipped, enabled, max(1, every)
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self.last = 0.0

    def line(self) -> str:
        elapsed = time.monotonic() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.skipped - self.done
        eta = left / rate if rate > 0 else float("nan")
        return (f"{self.skipped + self.done}/{self.total} cases ({self.failed} failed"
                + (f", {self.skipped} from an earlier run" if self.skipped else "")
                + f"), {rate:.2f} cases/s, elapsed {_duration(elapsed)}, ETA {_duration(eta)}")

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty and (now - self.last > 0.25 or self.skipped + self.done == self.total):
            self.last = now
            frac = (self.skipped + self.done) / max(1, self.total)
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r[{bar:<30}] {self.line()} ")
            self.stream.flush()
        elif not self.tty and (self.done % self.every == 0 or self.skipped + self.done == self.total):
            self.stream.write(f"iqv-sweep: {self.line()}\n")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.done:
            self.stream.write("\n")
            self.stream.flush()

    def note(self, text: str) -> None:
        if self.enabled:
            if self.tty and self.done:
                self.stream.write("\n")
            self.stream.write(f"iqv-sweep: {text}\n")
            self.stream.flush()
