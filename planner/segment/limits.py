"""Which segments a segmentation may use (both methods apply the same limits)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .objective import SegmentScorer


@dataclass(frozen=True)
class SegmentLimits:
    """At least `min_notes` entries per segment; at most `max_notes` entries and `max_beats` beats
    (clamped rhythms; None: no limit). A segment of fewer than 2·min_notes entries cannot be split and is
    always allowed, so every melody has a segmentation.

    Why maxima by default: f4 is clipped at 1, so the mean objective charges a 100-beat segment no more
    than a 4-beat one, and without a cap both methods pick sweeps of dozens of beats on real songs. The
    defaults — two 4/4 bars (4·v at v = 2), 32 entries — keep a segment within short-term auditory
    memory and make `optimal` O(n·L). `SegmentLimits.none()` is the paper as written.
    """

    min_notes: int = 2
    max_notes: int | None = 32
    max_beats: float | None = 8.0

    def __post_init__(self) -> None:
        if self.min_notes < 1:
            raise ValueError("min_notes must be >= 1")
        if self.max_notes is not None and self.max_notes < 2 * self.min_notes - 1:
            raise ValueError(f"max_notes must be >= {2 * self.min_notes - 1} (2·min_notes − 1) or none")
        if self.max_beats is not None and not self.max_beats > 0:
            raise ValueError("max_beats must be > 0 or none")

    @classmethod
    def none(cls, min_notes: int = 2) -> SegmentLimits:
        """No maximum: the paper's search space."""
        return cls(min_notes, None, None)

    @property
    def unsplittable(self) -> int:
        """Segments shorter than this (in entries) cannot be split and are always allowed."""
        return 2 * self.min_notes

    def longest(self, size: int) -> int:
        """The longest allowed segment in entries, for a melody of `size` entries."""
        top = size if self.max_notes is None else max(self.max_notes, self.unsplittable - 1)
        return min(top, size)

    def allowed(self, scorer: SegmentScorer, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """True for each segment [start, stop) these limits allow (start >= 0 and stop > start assumed)."""
        length = stops - starts
        short = length < self.unsplittable
        ok = length >= min(self.min_notes, scorer.size)
        if self.max_notes is not None:
            ok &= short | (length <= self.max_notes)
        if self.max_beats is not None:
            ok &= short | (scorer.rhythm_beats(starts, stops) <= self.max_beats + 1e-9)
        return ok
