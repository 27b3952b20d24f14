"""Musical time: the tempo map (ticks ↔ seconds) and the meter map (ticks ↔ beats, bars).

Units: MIDI ticks (integers in the file), seconds, and *beats*. A beat is the metrical beat of the
time signature in force: the denominator's note value (a quarter in 3/4 and 4/4, a half in 2/2), or a
dotted value in compound metres (6/8, 9/8, 12/8 count 2, 3, 4 dotted-quarter beats a bar). Both maps are
piecewise linear in ticks, so every conversion is vectorised with NumPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_US_PER_QUARTER = 500_000  # MIDI default tempo: 120 quarter notes per minute
MIN_BPM = 5.0  # slower than this (in quarter notes a minute) is not a real tempo
MAX_BPM = 1000.0  # faster than this is not a real tempo either


def _segment_index(starts: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of the piecewise segment (starting at `starts`, sorted) that holds each value."""
    return np.clip(np.searchsorted(starts, values, side="right") - 1, 0, len(starts) - 1)


@dataclass(frozen=True)
class TempoMap:
    """Tempo changes of a song, and conversions between ticks and seconds.

    `change_ticks[i]` is where tempo `us_per_quarter[i]` (microseconds per quarter note) starts;
    the first change is at tick 0. `change_seconds[i]` is the time of that change in seconds.
    """

    ticks_per_quarter: int
    change_ticks: np.ndarray
    us_per_quarter: np.ndarray
    change_seconds: np.ndarray

    @classmethod
    def from_changes(cls, ticks_per_quarter: int, changes: list[tuple[int, int]]) -> TempoMap:
        """Build from (tick, µs per quarter) pairs in any order; later duplicates at a tick win."""
        by_tick: dict[int, int] = {0: DEFAULT_US_PER_QUARTER}
        for tick, tempo in sorted(changes, key=lambda c: c[0]):
            by_tick[int(tick)] = int(tempo)
        ticks = np.array(sorted(by_tick), dtype=np.int64)
        tempos = np.array([by_tick[t] for t in ticks], dtype=np.float64)
        seconds_per_tick = tempos / 1e6 / ticks_per_quarter
        seconds = np.concatenate([[0.0], np.cumsum(np.diff(ticks) * seconds_per_tick[:-1])])
        return cls(ticks_per_quarter, ticks, tempos, seconds)

    def seconds(self, ticks: np.ndarray | float) -> np.ndarray:
        """Seconds from the song's start at the given ticks (vectorised)."""
        t = np.asarray(ticks, dtype=np.float64)
        i = _segment_index(self.change_ticks, t)
        seconds_per_tick = self.us_per_quarter[i] / 1e6 / self.ticks_per_quarter
        return self.change_seconds[i] + (t - self.change_ticks[i]) * seconds_per_tick

    def ticks(self, seconds: np.ndarray | float) -> np.ndarray:
        """Ticks (fractional) at the given seconds from the start (vectorised; inverse of `seconds`)."""
        s = np.asarray(seconds, dtype=np.float64)
        i = _segment_index(self.change_seconds, s)
        ticks_per_second = 1e6 * self.ticks_per_quarter / self.us_per_quarter[i]
        return self.change_ticks[i] + (s - self.change_seconds[i]) * ticks_per_second

    def bpm(self) -> np.ndarray:
        """Tempo of each segment in quarter notes per minute."""
        return 60e6 / self.us_per_quarter


@dataclass(frozen=True)
class TimeSignature:
    """A time signature starting at `tick`: numerator / denominator as written in the file."""

    tick: int
    numerator: int
    denominator: int

    @property
    def compound(self) -> bool:
        """6/8, 9/8, 12/8 (and /16): the beat is a dotted note of three denominator units."""
        return self.numerator in (6, 9, 12) and self.denominator >= 8

    def beat_ticks(self, ticks_per_quarter: int) -> float:
        """Length of one beat in ticks."""
        unit = ticks_per_quarter * 4.0 / self.denominator
        return unit * 3 if self.compound else unit

    @property
    def beats_per_bar(self) -> int:
        return self.numerator // 3 if self.compound else self.numerator


@dataclass(frozen=True)
class MeterMap:
    """Time signatures of a song, and conversions between ticks and beats.

    Each signature starts a new bar at its tick (a change mid-bar starts a bar there).
    """

    ticks_per_quarter: int
    signatures: tuple[TimeSignature, ...]
    change_ticks: np.ndarray
    beat_ticks: np.ndarray
    change_beats: np.ndarray

    @classmethod
    def from_signatures(cls, ticks_per_quarter: int, signatures: list[TimeSignature]) -> MeterMap:
        """Build from signatures in any order; 4/4 is assumed before the first one."""
        by_tick: dict[int, TimeSignature] = {0: TimeSignature(0, 4, 4)}
        for sig in sorted(signatures, key=lambda s: s.tick):
            by_tick[sig.tick] = sig
        sigs = tuple(by_tick[t] for t in sorted(by_tick))
        ticks = np.array([s.tick for s in sigs], dtype=np.float64)
        lengths = np.array([s.beat_ticks(ticks_per_quarter) for s in sigs])
        beats = np.concatenate([[0.0], np.cumsum(np.diff(ticks) / lengths[:-1])])
        return cls(ticks_per_quarter, sigs, ticks, lengths, beats)

    def beats(self, ticks: np.ndarray | float) -> np.ndarray:
        """Beats from the song's start at the given ticks (vectorised)."""
        t = np.asarray(ticks, dtype=np.float64)
        i = _segment_index(self.change_ticks, t)
        return self.change_beats[i] + (t - self.change_ticks[i]) / self.beat_ticks[i]

    def ticks(self, beats: np.ndarray | float) -> np.ndarray:
        """Ticks (fractional) at the given beats from the start (vectorised; inverse of `beats`)."""
        b = np.asarray(beats, dtype=np.float64)
        i = _segment_index(self.change_beats, b)
        return self.change_ticks[i] + (b - self.change_beats[i]) * self.beat_ticks[i]

    def beat_ticks_at(self, ticks: np.ndarray | float) -> np.ndarray:
        """Length of the beat in ticks at the given ticks (vectorised)."""
        return self.beat_ticks[_segment_index(self.change_ticks, np.asarray(ticks, dtype=np.float64))]

    def signature_at(self, tick: float) -> TimeSignature:
        return self.signatures[int(_segment_index(self.change_ticks, np.asarray(tick)))]


@dataclass(frozen=True)
class BeatGrid:
    """Every metrical beat of a song: its position in beats, time in seconds, and whether a bar starts."""

    beats: np.ndarray
    seconds: np.ndarray
    ticks: np.ndarray
    bar_start: np.ndarray

    @classmethod
    def build(cls, tempo: TempoMap, meter: MeterMap, end_tick: float) -> BeatGrid:
        """All beats from tick 0 up to `end_tick` (inclusive of a beat exactly at the end)."""
        beat_ticks: list[np.ndarray] = []
        bar_flags: list[np.ndarray] = []
        bounds = list(meter.change_ticks[1:]) + [max(float(end_tick), 0.0) + 1e-9]
        pieces = zip(meter.signatures, meter.change_ticks, bounds, meter.beat_ticks, strict=True)
        for sig, start, stop, length in pieces:
            if stop <= start:
                continue
            count = int(np.floor((stop - start) / length - 1e-9)) + 1
            k = np.arange(count)
            beat_ticks.append(start + k * length)
            bar_flags.append(k % max(sig.beats_per_bar, 1) == 0)
        ticks = np.concatenate(beat_ticks) if beat_ticks else np.zeros(1)
        flags = np.concatenate(bar_flags) if bar_flags else np.ones(1, dtype=bool)
        keep = ticks <= end_tick + 1e-6
        ticks, flags = ticks[keep], flags[keep]
        return cls(meter.beats(ticks), tempo.seconds(ticks), ticks, flags)

    @property
    def bar_seconds(self) -> np.ndarray:
        """Start time of every bar in seconds."""
        return self.seconds[self.bar_start]
