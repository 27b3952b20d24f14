"""Online segmentation for live input: the same objective, over a sliding window, committed with a
bounded look-ahead.

As the melody grows, the uncommitted tail (everything after the last committed segment) is segmented
with the exact optimiser; every segment of that solution except the last `lookahead_segments` is
committed for good (the planner may start drawing it), the rest may still change as notes arrive.
The tail is what gets re-solved, so each update costs O(tail · L), not O(melody).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..music import Melody
from .limits import SegmentLimits
from .objective import Objective, SegmentScorer
from .optimal import optimal_bounds


@dataclass
class OnlineSegmenter:
    objective: Objective = field(default_factory=Objective)
    limits: SegmentLimits = field(default_factory=SegmentLimits)
    lookahead_segments: int = 1
    committed: list[tuple[int, int]] = field(default_factory=list)  # [(first, stop)] in entries
    pending: list[tuple[int, int]] = field(default_factory=list)  # the tail's current, uncommitted segments

    @property
    def committed_until(self) -> int:
        return self.committed[-1][1] if self.committed else 0

    def update(self, melody: Melody) -> list[tuple[int, int]]:
        """Segment the melody so far; returns the segments committed by this update."""
        start = self.committed_until
        tail = melody.entries(start)
        if len(tail) < 2 * self.limits.min_notes:
            self.pending = [(start, len(melody))] if len(tail) else []
            return []
        scorer = SegmentScorer(tail, self.objective)
        # The density term compares with the whole melody so far, as offline.
        scorer.global_density = SegmentScorer(melody, self.objective).global_density
        bounds, _ = optimal_bounds(scorer, self.limits)
        keep = max(0, len(bounds) - self.lookahead_segments)
        new = [(start + a, start + b) for a, b in bounds[:keep]]
        self.pending = [(start + a, start + b) for a, b in bounds[keep:]]
        self.committed.extend(new)
        return new

    def rebase(self, entries: int) -> int:
        """Forget the committed segments that end at or before entry `entries` and count entries from
        there (a live window moved on); returns how many segments were dropped."""
        dropped = [s for s in self.committed if s[1] <= entries]
        self.committed = [(a - entries, b - entries) for a, b in self.committed[len(dropped):]]
        self.pending = [(a - entries, b - entries) for a, b in self.pending]
        return len(dropped)

    def finish(self, melody: Melody) -> list[tuple[int, int]]:
        """The melody has ended: commit everything left."""
        start = self.committed_until
        if start >= len(melody):
            return []
        tail = melody.entries(start)
        if len(tail) < 2 * self.limits.min_notes:
            new = [(start, len(melody))]
        else:
            scorer = SegmentScorer(tail, self.objective)
            scorer.global_density = SegmentScorer(melody, self.objective).global_density
            new = [(start + a, start + b) for a, b in optimal_bounds(scorer, self.limits)[0]]
        self.committed.extend(new)
        return new
