"""A progress bar on the terminal while long work runs (segmenting, retargeting, rendering, writing a
BVH or a preview): tqdm's, terminal-aware — a log file or a pipe gets nothing (no `\\r` in logs)."""

from __future__ import annotations

import sys
from typing import TextIO

from tqdm import tqdm

REDRAW_S = 0.25  # at most four redraws a second


class ProgressLine:
    """Call it with the fraction done (0–1): `label ███▌   45 % 0:03<0:04` on stderr, cleared when the
    block ends; only on a terminal. Ctrl-C stays what it is — the work stops, the command exits 130."""

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.bar = tqdm(total=100, desc=label, file=stream or sys.stderr, leave=False, mininterval=REDRAW_S,
                        disable=not bool(getattr(stream or sys.stderr, "isatty", lambda: False)()),
                        bar_format="{desc} {bar:20} {percentage:3.0f} % {elapsed}<{remaining}")

    def __call__(self, fraction: float) -> None:
        done = round(min(max(fraction, 0.0), 1.0) * 100)
        if done > self.bar.n:
            self.bar.update(done - self.bar.n)

    def frames(self, done: int, total: int) -> None:
        """The same, as frame `done` of `total` (matplotlib's `progress_callback`)."""
        self(done / max(total, 1))

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.close()
