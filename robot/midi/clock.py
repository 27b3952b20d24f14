"""Tempo and beat phase from MIDI clock (24 clocks per quarter note), fitted, not from single intervals.

Single clock intervals jitter (1 ms of jitter is ±8 BPM at 120 BPM), so the tracker fits a line,
time = t0 + period · clock_index, by least squares over the last `window` clocks. Start (0xFA) makes
the next clock beat 1; Continue (0xFB) resumes counting; Stop (0xFC) pauses; Song Position Pointer
(0xF2, in 16th notes) sets the count. A gap of two to four periods counts the clocks lost in it (a
busy USB or JACK link drops one now and then), so the count keeps its place in the bar — unless the
next clock follows at once: then they were late, not lost, and the count is put back. `beat_at(t)`
predicts the beat (in quarter notes) at any time, so accents can be scheduled on beats that have not
happened yet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CLOCKS_PER_QUARTER = 24
MAX_MISSED_CLOCKS = 3  # a gap of up to this many clocks is counted as lost clocks; a longer one is a pause
MIN_INTERVALS = 12  # lost clocks are looked for once this many intervals were seen


@dataclass
class ClockTracker:
    window: int = 48
    running: bool = False
    _count: int = 0  # clocks since beat 1 (the position of the next clock)
    _times: list[float] = field(default_factory=list)
    _indexes: list[int] = field(default_factory=list)
    _assumed_lost: int = 0  # clocks the last gap was taken to have lost (until the next clock confirms it)

    def feed(self, message_type: str, now_s: float, song_position_16ths: int | None = None) -> None:
        if message_type == "start":
            self.running, self._count = True, 0
            self._times.clear()
            self._indexes.clear()
        elif message_type == "continue":
            self.running = True
        elif message_type == "stop":
            self.running = False
        elif message_type == "songpos" and song_position_16ths is not None:
            self._count = song_position_16ths * CLOCKS_PER_QUARTER // 4
            self._times.clear()
            self._indexes.clear()
        elif message_type == "clock" and self.running:
            missed = 0
            # In periods of the median recent interval: measured times only, so a mistake here cannot feed
            # back through the fitted line (a lost clock does not move the median). Clocks that came in a
            # burst (one arrival time: a starved machine, a busy link) give no period to measure gaps by.
            period = float(np.median(np.diff(self._times[-2 * MIN_INTERVALS :]))) if len(self._times) > MIN_INTERVALS \
                else 0.0
            if period > 0:
                gap = (now_s - self._times[-1]) / period
                if self._assumed_lost and gap < 0.5:  # no loss: those clocks were late and come in a burst
                    self._indexes[-1] -= self._assumed_lost
                    self._count -= self._assumed_lost
                elif 1 <= round(gap) - 1 <= MAX_MISSED_CLOCKS:  # clocks lost on the way: count them
                    missed = round(gap) - 1
            self._assumed_lost = missed
            self._count += missed
            self._times.append(now_s)
            self._indexes.append(self._count)
            self._count += 1
            del self._times[: -self.window]
            del self._indexes[: -self.window]

    def fit(self) -> tuple[float, float] | None:
        """(seconds per clock, time of clock 0 = beat 0) fitted over the last clocks, or None."""
        if len(self._times) < 3:
            return None
        period, t0 = np.polyfit(np.array(self._indexes, dtype=float), np.array(self._times), 1)
        return (float(period), float(t0)) if period > 0 else None

    @property
    def bpm(self) -> float | None:
        fit = self.fit()
        return None if fit is None or fit[0] <= 0 else 60.0 / (fit[0] * CLOCKS_PER_QUARTER)

    def beat_at(self, t_s: float) -> float | None:
        """The beat (quarter notes since beat 1, fractional) at time t, from the fitted clock."""
        fit = self.fit()
        if fit is None:
            return None
        period, t0 = fit
        return (t_s - t0) / period / CLOCKS_PER_QUARTER

    def time_of_beat(self, beat: float) -> float | None:
        """When a (future) beat will happen."""
        fit = self.fit()
        if fit is None:
            return None
        period, t0 = fit
        return t0 + beat * CLOCKS_PER_QUARTER * period
