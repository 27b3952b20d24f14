"""Online planning (live mode): the melody grows note by note; each update plans the window still being drawn.

`LivePlanner.plan(now)` returns a MotionPlan in *music time* (the session clock at which a note arrived)
for a window of the melody: from the first entry of the oldest segment still being drawn to the newest
note. The offline pieces do the work, with live state carried between windows:
- segments: `OnlineSegmenter` (the offline objective over the uncommitted tail); committed segments
  never change; the open last segment sweeps as if it lasted the mean committed segment length;
- sweep direction: from the global index of the window's first segment;
- keys already drawn (up to the current plan time plus `FREEZE_S`) keep their positions;
- beats: the melody's beats come from the live `BeatMap`; isBeat from the rhythm notes when any arrived
  (drums, the bass side of a split), else from the predicted beat grid;
- the choreography of a song file on a texture of the *predicted* beats (`_texture`: 4/4 from beat 0
  — the clock's start, or the first note —, sounding while the melody plays and for two beats after it,
  loudness from the last notes' intensity against the loudest heard so far): the body on the meter (or
  the paper's sway on alternating beats), the accents' metrical level, dynamics and the left hand's
  pulse; bar numbers are absolute, so every window agrees on the sides. `body_shift_s` moves the body
  so it lands on the beat as the audience hears it. (No groove: live mode hears the melody and the
  rhythm, not an accompaniment to dance to.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..music.beat_map import BeatMap, BeatSource
from ..music.live_notes import LiveNote, NoteTracker
from ..music.melody import INTENSITY_MAX, Melody, RhythmSource, melody_from_notes
from ..music.texture import Texture
from ..segment import Objective, SegmentLimits, segmentation_from_bounds
from ..segment.online import OnlineSegmenter
from ..style import Style
from .body import RETURN, SWING, body_from_unit, meter_body_keys
from .dynamics import motion_size
from .left_hand import left_hand_keys, with_pulse
from .meter import thin_accents
from .plan import ChannelKeys, MotionPlan, beat_accents, plan_from_keys
from .right_hand import plan_right_hand

FREEZE_S = 0.05  # keys this close to the plan time being drawn are not moved any more
MAX_WINDOW_NOTES = 256  # a flood of notes never makes a window (and a replan) longer than this
SILENT_BEATS = 2.0  # no melody onset for this long: the body returns to rest
BODY_AHEAD_BEATS = 2.0  # sway keys are planned this far ahead of now
RECENT_NOTES = 4  # the sway's amplitude: the mean intensity of the last notes
BEATS_PER_BAR = 4  # live mode does not know the meter: 4/4 from beat 0


@dataclass
class LivePlanner:
    """The planner of a live session: `notes` as they arrive (session seconds), the beat grid as
    `beats` knows it (robot/live/beats.py), planned with `style`."""

    style: Style
    notes: NoteTracker
    beats: BeatSource
    body_shift_s: float = 0.0  # sway keys at beat time + this (music heard later: +delay; drawn later: −lag)

    def __post_init__(self) -> None:
        limits = SegmentLimits(max_notes=self.style.max_segment_notes or None,
                               max_beats=self.style.max_segment_beats or None)
        self.segmenter = OnlineSegmenter(Objective(self.style.weights, self.style.v), limits, lookahead_segments=2)
        self._first_note = 0  # index (among melody notes) of the window's first note
        self._first_segment = 0  # global index of the window's first segment
        self._fixed: dict[int, np.ndarray] = {}  # onset (µs) → key position of keys already drawn
        self._segment_beats: list[float] = []  # lengths of committed segments (beats)
        self._counted = 0  # committed segments whose length is in _segment_beats
        self._loudest = 0.0  # the loudest level heard so far (0–1): dynamics are relative to it

    def window_notes(self) -> list[LiveNote]:
        """The melody notes from the window's first on (a window, not the whole show: replans stay cheap)."""
        return [self.notes.notes[i] for i in self.notes.melody[self._first_note :]]

    def last_onset_s(self) -> float | None:
        melody = self.notes.melody
        return self.notes.notes[melody[-1]].start_s if melody else None

    def plan(self, now_s: float, drawn_s: float) -> MotionPlan | None:
        """The plan of the current window at session time now_s, while plan time drawn_s is being drawn;
        None before the first melody note or when the beat grid is unknown."""
        beat_map = self.beats.beat_map()
        notes = self.window_notes()
        if beat_map is None or not notes:
            return None
        if len(notes) > MAX_WINDOW_NOTES:  # a flood: start the window afresh at the newest notes
            self._first_note += len(notes) - MAX_WINDOW_NOTES
            self._first_segment += len(self.segmenter.committed) + 1
            self.segmenter.committed, self.segmenter.pending, self._counted = [], [], 0
            notes = notes[-MAX_WINDOW_NOTES:]
        melody = self._melody(notes, now_s, beat_map)
        sounding = any(n.end_s is None for n in notes)
        texture = self._texture(melody, now_s, beat_map, sounding)
        melody = thin_accents(melody, texture, self.style.min_accent_s)
        final = _final_entries(melody, notes)
        self.segmenter.update(melody.entries(0, final))
        pending = list(self.segmenter.pending)
        if self.segmenter.committed_until < len(melody):  # the entries not final yet join the open segment
            first = pending.pop()[0] if pending else self.segmenter.committed_until
            pending.append((first, len(melody)))
        self._segment_beats.extend(self._committed_beats(melody))
        bounds = self.segmenter.committed + pending
        segmentation = segmentation_from_bounds(melody, bounds, self.segmenter.objective)
        open_beats = float(np.mean(self._segment_beats[-8:])) if self._segment_beats else 2.0 * self.style.v
        onset_keys = _onset_keys(melody)
        fixed_index = {i: self._fixed[k] for i, k in enumerate(onset_keys) if k in self._fixed}
        size = motion_size(melody, texture, self.style)
        keys = plan_right_hand(melody, segmentation, self.style, self._first_segment, open_beats, fixed_index, size)
        for i, key in enumerate(onset_keys):
            if melody.onset_s[i] <= drawn_s + FREEZE_S:
                self._fixed.setdefault(key, keys.positions[i].copy())
        duration = float(melody.onset_s[-1] + melody.sound_s[-1])
        accented, beat_size = beat_accents(texture, self.style)
        left = with_pulse(left_hand_keys(melody, self.style, size), texture, accented, beat_size, self.style)
        if self.style.body_rhythm == "meter":
            waist, head = meter_body_keys(texture, accented, beat_size, self.style)
            waist, head = [(t + self.body_shift_s, v, k) for t, v, k in (waist, head)]
        else:
            waist, head = body_from_unit(*self._sway_keys(melody, now_s, beat_map, sounding), self.style)
        plan = plan_from_keys(melody, segmentation, self.style, ChannelKeys(keys, left, waist, head), duration,
                              beat_map.period_s)
        self._move_window(melody, drawn_s)
        return plan

    # ---- pieces ---------------------------------------------------------------------------------------
    def _melody(self, notes: list[LiveNote], now_s: float, beat_map: BeatMap) -> Melody:
        start = np.array([n.start_s for n in notes])
        end = np.array([n.end_s if n.end_s is not None else max(now_s, n.start_s) for n in notes])
        pitch = np.array([n.pitch for n in notes])
        order = np.lexsort((-pitch, start))
        rhythm = self._rhythm(float(start[0]) - 1.0, now_s, beat_map)
        return melody_from_notes(pitch[order], np.array([n.velocity for n in notes])[order],
                                 beat_map.beat_at(start[order]), beat_map.beat_at(end[order]),
                                 beat_map.seconds_at, rhythm)

    def _rhythm(self, since_s: float, now_s: float, beat_map: BeatMap) -> RhythmSource:
        """isBeat's rhythm onsets as offline: the drums' kicks and snares (else every drum hit); with no
        drums, the predicted beat grid."""
        drums = []
        for i in reversed(self.notes.drums):  # the recent ones only
            if self.notes.notes[i].start_s < since_s:
                break
            drums.append(self.notes.notes[i])
        if self.notes.drums:
            carrying = [n.start_s for n in drums if n.beat_strength == 2]
            onsets = np.sort(np.array(carrying or [n.start_s for n in drums], dtype=np.float64))
            return RhythmSource("track", onsets, detail="live drums")
        return RhythmSource("grid", beat_map.beats_between(since_s, now_s + 1.0)[1])

    def _committed_beats(self, melody: Melody) -> list[float]:
        out = [float(melody.onset_beat[b - 1] + melody.rhythm_beats[b - 1] - melody.onset_beat[a])
               for a, b in self.segmenter.committed[self._counted :]]
        self._counted = len(self.segmenter.committed)
        return out

    def _move_window(self, melody: Melody, drawn_s: float) -> None:
        """Start the window at the latest committed boundary on a note that was drawn over a second ago."""
        committed = self.segmenter.committed
        drop = 0
        for d in range(1, len(committed)):
            boundary = committed[d][0]
            if melody.onset_s[boundary] >= drawn_s - 1.0:
                break
            if not melody.is_rest[boundary]:
                drop = d
        if drop == 0:
            return
        entries = committed[drop][0]
        self._first_note += int(np.count_nonzero(~melody.is_rest[:entries]))
        self._first_segment += self.segmenter.rebase(entries)
        self._counted = max(0, self._counted - drop)
        cutoff = _onset_key(drawn_s - 2.0)
        self._fixed = {k: v for k, v in self._fixed.items() if k >= cutoff}

    def _texture(self, melody: Melody, now_s: float, beat_map: BeatMap, sounding: bool) -> Texture:
        """The predicted beats from a beat before the window to BODY_AHEAD_BEATS after now, as a texture
        (see the module docstring)."""
        period = beat_map.period_s
        start = float(melody.onset_s[0])
        numbers, times = beat_map.beats_between(start - period, now_s + BODY_AHEAD_BEATS * period)
        if len(numbers) == 0:
            numbers = np.array([int(np.floor(beat_map.beat_at(start)))])
            times = beat_map.seconds_at(numbers)
        notes = ~melody.is_rest
        onsets = melody.onset_s[notes]
        level = float(np.clip(np.mean(melody.intensity[notes][-RECENT_NOTES:]) / INTENSITY_MAX, 0.0, 1.0))
        self._loudest = max(self._loudest, level)
        silent_after = max(float(onsets[-1]), now_s if sounding else -np.inf) + SILENT_BEATS * period
        playing = (times >= float(onsets[0]) - period) & (times <= silent_after)
        energy = np.where(playing, level / max(self._loudest, 1e-9), 0.0)
        count = len(numbers)
        return Texture(start_s=times, start_beat=numbers.astype(np.float64), period_s=np.full(count, period),
                       bar=numbers // BEATS_PER_BAR, in_bar=numbers % BEATS_PER_BAR,
                       bar_beats=np.full(count, BEATS_PER_BAR), sounding=playing,
                       loudness=np.where(playing, level, 0.0), onsets=np.zeros(count, dtype=np.int64),
                       energy=energy, low_pitch=np.full(count, -1), duration_s=float(times[-1] + period))

    def _sway_keys(self, melody: Melody, now_s: float, beat_map: BeatMap,
                   sounding: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sway keys on the predicted beats from the window's start to BODY_AHEAD_BEATS after now (a
        melody note still sounding counts as playing)."""
        every = max(1, int(np.ceil(self.style.sway_min_beats)))
        start = float(melody.onset_s[0])
        numbers, times = beat_map.beats_between(start - beat_map.period_s, now_s + BODY_AHEAD_BEATS * beat_map.period_s)
        notes = ~melody.is_rest
        onsets = melody.onset_s[notes]
        level = float(np.clip(np.mean(melody.intensity[notes][-RECENT_NOTES:]) / INTENSITY_MAX, 0.0, 1.0))
        silent_after = max(float(onsets[-1]), now_s if sounding else -np.inf) + SILENT_BEATS * beat_map.period_s
        key_times, angles, kinds = [], [], []
        for number, t in zip(numbers, times, strict=True):
            if number % every:
                continue
            playing = float(onsets[0]) - beat_map.period_s <= t <= silent_after
            key_times.append(t + self.body_shift_s)
            angles.append(level * (1.0 if (number // every) % 2 == 0 else -1.0) if playing else 0.0)
            kinds.append(SWING if playing else RETURN)
        if not key_times:
            return np.array([start]), np.array([0.0]), np.array([RETURN])
        return np.array(key_times), np.array(angles), np.array(kinds)


def _final_entries(melody: Melody, notes: list[LiveNote]) -> int:
    """How many leading entries are final: all but a last note still sounding (its length, and whether a
    rest follows it, are not known yet)."""
    if notes and notes[-1].end_s is None:
        return int(np.flatnonzero(~melody.is_rest)[-1])
    return len(melody)


def _onset_key(t_s: float) -> int:
    return int(round(t_s * 1e6))


def _onset_keys(melody: Melody) -> list[int]:
    return [_onset_key(float(t)) for t in melody.onset_s]
