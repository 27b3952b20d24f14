"""The live beat grid: where the beats are and will be, from MIDI clock, a given tempo, or the onsets.

Every source gives a `BeatMap` snapshot, a straight line between seconds (the session clock) and beats
(quarter notes since beat 1, fractional), which the planner uses for the melody's beats and to schedule
accents, sway and nods on beats that have not happened yet. `LiveBeats` picks the best source there is:
a running, fitted MIDI clock; else `OnsetTempo` (`--bpm` for the tempo, or the median inter-onset
interval folded into 80–160 BPM; the phase from the notes that fall near a predicted beat — of the
notes that carry the beat best: kick and snare, else rhythm notes, else the melody).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from midi_dancer.planner.music.beat_map import BeatMap

from ..midi.clock import CLOCKS_PER_QUARTER, ClockTracker

DEFAULT_BPM = 120.0
FOLD_BPM = (80.0, 160.0)  # an estimated tempo is doubled or halved into this range
MIN_IOI_S = 0.08  # onsets closer than this are one onset (a chord, a flam)
PHASE_GAIN = 0.3  # an onset near a predicted beat pulls the phase this much of the way toward it
PHASE_WINDOW_BEATS = 0.15  # only onsets this near a predicted beat correct the phase


@dataclass
class OnsetTempo:
    """Tempo from `bpm` (fixed) or estimated from onsets; phase from onsets that fall near a beat."""

    bpm: float | None = None
    history: int = 24  # inter-onset intervals the estimate uses
    _onsets: deque = field(init=False, repr=False)
    _origin: float | None = None
    _strongest: int = 0

    def __post_init__(self) -> None:
        self._onsets = deque(maxlen=self.history + 1)

    def onset(self, t_s: float, strength: int = 0) -> None:
        """A note began at t_s. `strength` says how well it carries the beat (2: kick or snare, 1: another
        rhythm note, 0: melody); once a stronger kind came, only that kind sets tempo and phase."""
        if strength < self._strongest:
            return
        if strength > self._strongest:
            self._strongest = strength
            self._onsets.clear()
        if self._onsets and t_s - self._onsets[-1] < MIN_IOI_S:
            return
        self._onsets.append(t_s)
        period = self.period_s
        if self._origin is None:
            self._origin = t_s  # the first onset is a beat
            return
        error = (t_s - self._origin) / period
        error -= round(error)
        if abs(error) <= PHASE_WINDOW_BEATS:
            self._origin += PHASE_GAIN * error * period

    @property
    def period_s(self) -> float:
        if self.bpm:
            return 60.0 / self.bpm
        intervals = np.diff(np.array(self._onsets))
        intervals = intervals[intervals >= MIN_IOI_S]
        if len(intervals) < 3:
            return 60.0 / DEFAULT_BPM
        period = float(np.median(intervals))
        low, high = 60.0 / FOLD_BPM[1], 60.0 / FOLD_BPM[0]
        while period < low:
            period *= 2
        while period > high:
            period /= 2
        return period

    def beat_map(self) -> BeatMap | None:
        if self._origin is None:
            return None
        return BeatMap(self._origin, self.period_s, "bpm" if self.bpm else "onsets")


class LinkBeats:
    """The beat of an Ableton Link session (robot/timing/link.py `LinkSession`), in session seconds:
    `origin_monotonic_s` is the monotonic time of session second 0 (set when the session starts)."""

    def __init__(self, session) -> None:
        self.session = session
        self.origin_monotonic_s = 0.0

    def beat_map(self) -> BeatMap:
        state = self.session.state()
        return BeatMap(state.time_of_beat(0.0) - self.origin_monotonic_s, 60.0 / state.tempo_bpm, "link")


@dataclass
class LiveBeats:
    """An Ableton Link session when joined (`link`, `live --link`), else MIDI clock when it runs, else the
    tempo from `--bpm` or the onsets."""

    clock: ClockTracker = field(default_factory=ClockTracker)
    onsets: OnsetTempo = field(default_factory=OnsetTempo)
    link: LinkBeats | None = None

    def beat_map(self) -> BeatMap | None:
        if self.link is not None:
            return self.link.beat_map()
        if self.clock.running:
            fit = self.clock.fit()
            if fit is not None:
                period, t0 = fit
                return BeatMap(t0, period * CLOCKS_PER_QUARTER, "clock")
        return self.onsets.beat_map()
