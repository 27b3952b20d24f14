"""Online segmentation for live input: the same objective, over a sliding window, committed with a
bounded look-ahead.

As the melody grows, the uncommitted tail (everything after the last committed segment) is segmented
with the exact optimiser; every segment of that solution except the last `lookahead_segments` is
committed for good (the planner may start drawing it), the rest may still change as notes arrive.
The tail is what gets re-solved, so each update costs O(tail · L), not O(melody).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.music import Melody
from planner.segment.limits import SegmentLimits
from planner.segment.objective import Objective, SegmentScorer
from planner.segment.optimal import optimal_bounds


@dataclass
class OnlineSegmenter:
    objective: Objective = field(default_factory=Objective)
    limits: SegmentLimits = field(default_factory=SegmentLimits)
    lookahead_segments: int = 1
    committed: list[tuple[int, int]] = field(default_factory=list)  # [(first, stop)] in entries

    @property
    def committed_until(self) -> int:
        return self.committed[-1][1] if self.committed else 0

    def update(self, melody: Melody) -> list[tuple[int, int]]:
        """Segment the melody so far; returns the segments committed by this update."""
        start = self.committed_until
        tail = melody.entries(start)
        if len(tail) < 2 * self.limits.min_notes:
            return []
        scorer = SegmentScorer(tail, self.objective)
        # The density term compares with the whole melody so far, as offline.
        scorer.global_density = SegmentScorer(melody, self.objective).global_density
        bounds, _ = optimal_bounds(scorer, self.limits)
        new = [(start + a, start + b) for a, b in bounds[: max(0, len(bounds) - self.lookahead_segments)]]
        self.committed.extend(new)
        return new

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
