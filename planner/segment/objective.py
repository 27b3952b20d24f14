"""The paper's segmentation objective (paper-spec §2): f = (w1·f1 + w2·f2 + w3·f3 + w4·f4) / Σw ∈ [0, 1].

For a segment s (a run of melody entries, notes and rests):
- f1 = 0 when the last entry is a rest or a beat, else 1;
- f2 = min(|pitchRange(s) − 12| / 12, 1), pitch range in semitones over the notes (0 with < 2 notes);
- f3 = |density_global − density_local|, density = beats / notes (0 for a segment without notes);
- f4 = min(|totalRhythm(s) − v| / v, 1), totalRhythm in beats, each rhythm clamped to 4 beats.

Scores of any set of segments come from prefix sums and a sparse table (range max/min), so they are
vectorised over arbitrary arrays of segment bounds; nothing loops per segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..music import Melody

OCTAVE = 12.0  # semitones: the range the arm shows best
RHYTHM_CLAMP_BEATS = 4.0  # rhythms above this count as this in the objective only


@dataclass(frozen=True)
class Objective:
    """Weights w1–w4 (≥ 0, not all 0) and the preferred segment length `v_beats` (> 0)."""

    weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    v_beats: float = 2.0

    def __post_init__(self) -> None:
        w = tuple(float(x) for x in self.weights)
        if len(w) != 4 or any(not np.isfinite(x) or x < 0 for x in w) or sum(w) <= 0:
            raise ValueError(f"weights must be four numbers >= 0, not all 0 (got {self.weights})")
        if not (np.isfinite(self.v_beats) and self.v_beats > 0):
            raise ValueError(f"v must be > 0 beats (got {self.v_beats})")
        object.__setattr__(self, "weights", w)


class _RangeTable:
    """Sparse table for O(1) range max and min over fixed arrays: entry k holds runs of 2**k."""

    def __init__(self, high: np.ndarray, low: np.ndarray) -> None:
        self.high, self.low = [high], [low]
        span = 1
        while 2 * span <= len(high):
            h, lo = self.high[-1], self.low[-1]
            self.high.append(np.maximum(h[:-span], h[span:]))
            self.low.append(np.minimum(lo[:-span], lo[span:]))
            span *= 2

    def query(self, starts: np.ndarray, stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(max, min) over [start, stop) for each pair; stop > start."""
        length = stops - starts
        level = np.floor(np.log2(np.maximum(length, 1))).astype(np.int64)
        high = np.empty(starts.shape)
        low = np.empty(starts.shape)
        for k in np.unique(level):
            at = level == k
            s, e = starts[at], stops[at] - (1 << int(k))
            high[at] = np.maximum(self.high[k][s], self.high[k][e])
            low[at] = np.minimum(self.low[k][s], self.low[k][e])
        return high, low


class SegmentScorer:
    """Scores f(s) of segments [start, stop) of one melody, vectorised over arrays of bounds."""

    def __init__(self, melody: Melody, objective: Objective | None = None) -> None:
        self.objective = objective or Objective()
        self.size = len(melody)
        notes = ~melody.is_rest
        self.ends_well = melody.is_rest | melody.is_beat  # f1 = 0 when the last entry is one of these
        rhythm = np.minimum(melody.rhythm_beats, RHYTHM_CLAMP_BEATS)
        self._rhythm = np.concatenate([[0.0], np.cumsum(rhythm)])
        self._notes = np.concatenate([[0], np.cumsum(notes)])
        self._beats = np.concatenate([[0], np.cumsum(melody.is_beat & notes)])
        pitch = melody.pitch.astype(np.float64)
        self._range = _RangeTable(np.where(notes, pitch, -np.inf), np.where(notes, pitch, np.inf))
        total_notes = int(self._notes[-1])
        self.global_density = float(self._beats[-1]) / total_notes if total_notes else 0.0

    def terms(self, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """f1…f4 (normalised, shape (4, k)) of segments [starts, stops)."""
        starts = np.asarray(starts, dtype=np.int64)
        stops = np.asarray(stops, dtype=np.int64)
        if np.any(stops <= starts) or np.any(starts < 0) or np.any(stops > self.size):
            raise ValueError("segments must be non-empty runs inside the melody")
        v = self.objective.v_beats
        f1 = (~self.ends_well[stops - 1]).astype(np.float64)
        high, low = self._range.query(starts, stops)
        pitch_range = np.where(np.isfinite(high), high - low, 0.0)
        f2 = np.minimum(np.abs(pitch_range - OCTAVE) / OCTAVE, 1.0)
        notes = self._notes[stops] - self._notes[starts]
        beats = self._beats[stops] - self._beats[starts]
        local = np.divide(beats, notes, out=np.zeros(len(starts)), where=notes > 0)
        f3 = np.abs(self.global_density - local)
        rhythm = self._rhythm[stops] - self._rhythm[starts]
        f4 = np.minimum(np.abs(rhythm - v) / v, 1.0)
        return np.stack([f1, f2, f3, f4])

    def scores(self, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """f(s) ∈ [0, 1] of segments [starts, stops)."""
        w = np.asarray(self.objective.weights)
        return w @ self.terms(starts, stops) / w.sum()

    def rhythm_beats(self, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """Total (clamped) rhythm of segments, in beats."""
        return self._rhythm[np.asarray(stops)] - self._rhythm[np.asarray(starts)]

    def mean_score(self, bounds: list[tuple[int, int]]) -> float:
        """The mean segment score of a segmentation given as [(start, stop), ...]."""
        starts, stops = np.array(bounds, dtype=np.int64).reshape(-1, 2).T
        return float(np.mean(self.scores(starts, stops)))
