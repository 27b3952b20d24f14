"""A progress line on the terminal while long work runs (segmenting, retargeting, writing a BVH)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

REDRAW_S = 0.25  # at most four redraws a second


class ProgressLine:
    """Call it with the fraction done (0–1): `label  45 %` is redrawn in place on stderr, at most every
    REDRAW_S, and cleared when the block ends. Only on a terminal: a log file or a pipe gets nothing
    (no `\\r` in logs). Ctrl-C stays what it is — the work stops, the command exits 130."""

    def __init__(self, label: str, stream: TextIO | None = None, now: Callable[[], float] = time.monotonic):
        self.label, self.stream, self.now = label, stream or sys.stderr, now
        self.shown = False
        self._last = -REDRAW_S
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, fraction: float) -> None:
        if not self.enabled or self.now() - self._last < REDRAW_S:
            return
        self._last = self.now()
        self.stream.write(f"\r{self.label} {min(max(fraction, 0.0), 1.0) * 100:3.0f} %")
        self.stream.flush()
        self.shown = True

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.shown:
            self.stream.write("\r" + " " * (len(self.label) + 6) + "\r")
            self.stream.flush()
