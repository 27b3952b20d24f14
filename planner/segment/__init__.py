"""Melody segmentation (paper-spec §2–3): each segment is one sweep of the hand.

    segments = segment_melody(melody)                               # exact optimum, default limits
    segments = segment_melody(melody, method="paper")               # the paper's interval DP
    segments = segment_melody(melody, Objective((1, 1, 1, 1), v_beats=2), limits=SegmentLimits.none())

Both methods minimise the same objective (objective.py) and return the same `Segment` type.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..music import Melody
from .limits import SegmentLimits
from .objective import Objective, SegmentScorer
from .optimal import optimal_bounds
from .paper import paper_bounds

METHODS = ("optimal", "paper")

__all__ = ["METHODS", "Objective", "Segment", "SegmentLimits", "SegmentScorer", "Segmentation", "segment_melody"]


@dataclass(frozen=True)
class Segment:
    """Melody entries [first, stop) as one segment, with its times and its score f ∈ [0, 1]."""

    first: int
    stop: int  # one past the last entry
    start_s: float
    end_s: float  # when the segment's last entry ends (= the next segment's start)
    start_beat: float
    end_beat: float
    score: float

    @property
    def size(self) -> int:
        return self.stop - self.first


@dataclass(frozen=True)
class Segmentation:
    """The segments of a melody, the method that found them, and their mean score."""

    segments: tuple[Segment, ...]
    method: str
    mean_score: float
    passes: int  # DP passes (optimal) or 1 (paper)

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self):
        return iter(self.segments)


def segment_melody(
    melody: Melody,
    objective: Objective | None = None,
    method: str = "optimal",
    limits: SegmentLimits | None = None,
    progress: Callable[[float], None] | None = None,
) -> Segmentation:
    """Cut a melody into segments by minimising the mean segment score (default limits: SegmentLimits());
    `progress` (the paper's method, the slow one) is told the fraction done."""
    limits = limits or SegmentLimits()
    scorer = SegmentScorer(melody, objective)
    if method == "optimal":
        bounds, passes = optimal_bounds(scorer, limits)
    elif method == "paper":
        bounds, passes = paper_bounds(scorer, limits, progress), 1
    else:
        raise ValueError(f"unknown segmentation method {method!r} (choose from {', '.join(METHODS)})")
    return _segmentation(melody, scorer, bounds, method, passes)


def segmentation_from_bounds(melody: Melody, bounds: list[tuple[int, int]], objective: Objective | None = None,
                             method: str = "online") -> Segmentation:
    """A Segmentation of the melody from given [first, stop) entry ranges (covering it in order)."""
    return _segmentation(melody, SegmentScorer(melody, objective), bounds, method, 1)


def _segmentation(
    melody: Melody, scorer: SegmentScorer, bounds: list[tuple[int, int]], method: str, passes: int
) -> Segmentation:
    starts, stops = np.array(bounds, dtype=np.int64).T
    scores = scorer.scores(starts, stops)
    end_beat = melody.onset_beat[stops - 1] + melody.rhythm_beats[stops - 1]
    end_s = np.append(melody.onset_s[stops[:-1]], melody.onset_s[-1] + melody.sound_s[-1])
    segments = tuple(
        Segment(int(a), int(b), float(melody.onset_s[a]), float(e_s), float(melody.onset_beat[a]), float(e_b),
                float(f))
        for a, b, e_s, e_b, f in zip(starts, stops, end_s, end_beat, scores, strict=True)
    )
    return Segmentation(segments, method, float(scores.mean()), passes)
