"""A beat grid as a straight line between seconds and beats: what live planning knows of the tempo
(robot/live/beats.py gives one from MIDI clock, a given tempo, the onsets or an Ableton Link session)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class BeatMap:
    """beat(t) = (t − origin_s) / period_s: seconds ↔ beats, vectorised."""

    origin_s: float  # the time of beat 0
    period_s: float  # seconds per beat (quarter note)
    source: str  # "clock", "bpm" or "onsets"

    @property
    def bpm(self) -> float:
        return 60.0 / self.period_s

    def beat_at(self, t_s: np.ndarray | float) -> np.ndarray:
        return (np.asarray(t_s, dtype=np.float64) - self.origin_s) / self.period_s

    def seconds_at(self, beats: np.ndarray | float) -> np.ndarray:
        return self.origin_s + np.asarray(beats, dtype=np.float64) * self.period_s

    def beats_between(self, start_s: float, end_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(beat numbers, times s) of the whole beats in [start_s, end_s]."""
        first, last = int(np.ceil(self.beat_at(start_s) - 1e-9)), int(np.floor(self.beat_at(end_s) + 1e-9))
        numbers = np.arange(first, last + 1)
        return numbers, self.seconds_at(numbers)


class BeatSource(Protocol):
    """Anything that knows the beat grid now, or not yet (None)."""

    def beat_map(self) -> BeatMap | None: ...
