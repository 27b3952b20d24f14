"""What the whole song does beat by beat — every track, not only the melody: `Texture`.

For every metrical beat of the grid (the span from one beat to the next): whether anything sounds, how
loud it is, how dense, and where the beat sits in its bar. The choreography reads it to dance through
intros and interludes, to weight the body's motion by the meter, and to size the motion by the
dynamics. Loudness of a note = velocity/127 · CC7/127 · CC11/127 (`NoteArray.level`); a beat's loudness
is the root mean square of the notes sounding in it, weighted by how long each sounds there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .melody import INTENSITY_MAX, Melody
from .song import Song
from .timing import _segment_index

MIN_SOUND_S = 0.1  # a drum hit (often one tick long) sounds at least this long
STRONG_WEIGHT = 0.6  # metrical weight of the beat that halves an even bar (beat 3 of 4/4)
WEAK_WEIGHT = 0.35  # metrical weight of every other beat (the downbeat's is 1)
SMOOTH_BEATS = 4  # loudness is smoothed over about this many beats (a bar of 4/4) for the energy
LOUD_PERCENTILE = 90  # the song's "loud" level: energy 1 at or above this percentile of its beats


@dataclass(frozen=True)
class Texture:
    """Per metrical beat i (from `start_s[i]` to `start_s[i + 1]`, the last to the song's end).

    start_s: beat times (s); start_beat: the same in beats; period_s: beat lengths (s); bar: bar
    number of each beat (0 = first bar); in_bar: beat number within its bar (0 = downbeat); bar_beats:
    beats in that bar; sounding: anything sounds during the beat; loudness: RMS note loudness in [0, 1]
    (0 when silent); onsets: note onsets in the beat (all tracks); energy: loudness smoothed over about
    a bar, relative to the song's loud level, in [0, 1]; low_pitch: the lowest pitch sounding in the
    beat (drums aside; -1 when none: the bass);
    duration_s: the song's length.
    """

    start_s: np.ndarray
    start_beat: np.ndarray
    period_s: np.ndarray
    bar: np.ndarray
    in_bar: np.ndarray
    bar_beats: np.ndarray
    sounding: np.ndarray
    loudness: np.ndarray
    onsets: np.ndarray
    energy: np.ndarray
    low_pitch: np.ndarray
    duration_s: float

    def __len__(self) -> int:
        return len(self.start_s)

    @property
    def weight(self) -> np.ndarray:
        """Metrical weight of each beat in (0, 1]: the downbeat 1, the middle of an even bar of four or
        more beats `STRONG_WEIGHT`, the others `WEAK_WEIGHT`."""
        middle = (self.bar_beats >= 4) & (self.bar_beats % 2 == 0) & (self.in_bar == self.bar_beats // 2)
        return np.select([self.in_bar == 0, middle], [1.0, STRONG_WEIGHT], WEAK_WEIGHT)

    def beat_at(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the beat whose span holds each time (s); times before the first beat get beat 0."""
        return _segment_index(self.start_s, np.asarray(t_s, dtype=np.float64))

    def sounding_at(self, t_s: np.ndarray) -> np.ndarray:
        """Whether anything sounds in the beat that holds each time (s)."""
        return self.sounding[self.beat_at(t_s)]

    def energy_at(self, t_s: np.ndarray) -> np.ndarray:
        """The energy (0–1) at each time (s), linear between beat starts."""
        return np.interp(np.asarray(t_s, dtype=np.float64), self.start_s, self.energy)


def song_texture(song: Song) -> Texture:
    """The texture of every track of a song on its beat grid."""
    grid = song.grid
    start, bar_start = grid.seconds.astype(np.float64), grid.bar_start.astype(bool)
    start_beat = grid.beats.astype(np.float64)
    if start[0] > 0:  # (the grid starts at tick 0; kept safe for grids that do not)
        start, bar_start = np.concatenate([[0.0], start]), np.concatenate([[True], bar_start])
        start_beat = np.concatenate([[0.0], start_beat])
    bar_start[0] = True
    bar = np.cumsum(bar_start) - 1
    in_bar = np.arange(len(start)) - np.flatnonzero(bar_start)[bar]
    notes = [t.notes for t in song.note_tracks]
    n_start = np.concatenate([n.start_s for n in notes])
    amplitude = np.concatenate([n.velocity / 127.0 * n.level for n in notes])
    pitched = ~np.concatenate([np.full(len(t.notes), t.is_drum) for t in song.note_tracks])
    return _texture(start, start_beat, bar, in_bar, float(song.duration_s), n_start,
                    np.concatenate([n.end_s for n in notes]), amplitude, np.concatenate([n.pitch for n in notes]),
                    pitched)


def _texture(start: np.ndarray, start_beat: np.ndarray, bar: np.ndarray, in_bar: np.ndarray, duration_s: float,
             n_start: np.ndarray, n_end: np.ndarray, amplitude: np.ndarray, pitch: np.ndarray,
             pitched: np.ndarray) -> Texture:
    """The Texture of notes (onsets, ends s, amplitudes 0–1, pitches; `pitched`: the notes that are not
    drums) on beats starting at `start` (s) and `start_beat`, numbered into bars by `bar` and `in_bar`;
    a note (a drum hit) sounds at least MIN_SOUND_S."""
    end = np.append(start[1:], max(duration_s, start[-1] + 1e-3))
    n_end = np.maximum(n_end, n_start + MIN_SOUND_S)
    sounding, loudness = _sound_per_beat(start, end, n_start, n_end, amplitude)
    low_pitch = _lowest_per_beat(start, n_start[pitched], n_end[pitched], pitch[pitched])
    onsets = np.bincount(_segment_index(start, np.unique(n_start)), minlength=len(start))
    return Texture(start, start_beat, end - start, bar, in_bar, np.bincount(bar - bar.min())[bar - bar.min()],
                   sounding, loudness, onsets, relative_energy(loudness, sounding), low_pitch, duration_s)


def _overlaps(start: np.ndarray, end: np.ndarray, n_start: np.ndarray, n_end: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (note, beat) pair that overlap, as (note index, beat index, overlap s) arrays, for beat spans
    [start, end) and notes [n_start, n_end)."""
    first = _segment_index(start, n_start)
    last = np.clip(np.searchsorted(start, n_end, side="left") - 1, 0, len(start) - 1)
    spans = np.maximum(last - first + 1, 1)
    index = np.repeat(np.arange(len(n_start)), spans)
    beat = np.repeat(first, spans) + (np.arange(len(index)) - np.repeat(np.cumsum(spans) - spans, spans))
    overlap = np.minimum(n_end[index], end[beat]) - np.maximum(n_start[index], start[beat])
    keep = overlap > 0
    return index[keep], beat[keep], overlap[keep]


def _lowest_per_beat(start: np.ndarray, n_start: np.ndarray, n_end: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """The lowest pitch sounding in each beat (-1 where none)."""
    end = np.append(start[1:], np.inf)
    index, beat, _ = _overlaps(start, end, n_start, n_end)
    low = np.full(len(start), 1 << 30)
    np.minimum.at(low, beat, pitch[index])
    return np.where(low == 1 << 30, -1, low)


def _sound_per_beat(start: np.ndarray, end: np.ndarray, n_start: np.ndarray, n_end: np.ndarray,
                    amplitude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(anything sounds, RMS amplitude weighted by overlap) for each beat span [start, end)."""
    index, beat, overlap = _overlaps(start, end, n_start, n_end)
    time = np.bincount(beat, overlap, minlength=len(start))
    power = np.bincount(beat, overlap * amplitude[index] ** 2, minlength=len(start))
    sounding = time > 0
    return sounding, np.sqrt(np.divide(power, time, out=np.zeros(len(start)), where=sounding))


def relative_energy(loudness: np.ndarray, sounding: np.ndarray) -> np.ndarray:
    """Loudness smoothed over about a bar and divided by the song's loud level, clipped to [0, 1] (silent
    beats 0): a crescendo rises to 1, a song that stays at one level is 1 throughout."""
    if not sounding.any():
        return np.zeros(len(loudness))
    kernel = np.hanning(SMOOTH_BEATS + 2)[1:-1]
    offset = (len(kernel) - 1) // 2

    def centred(x: np.ndarray) -> np.ndarray:  # np.convolve's "same", for signals shorter than the kernel too
        return np.convolve(x, kernel, mode="full")[offset : offset + len(x)]

    weight = centred(sounding.astype(float))
    smooth = np.divide(centred(loudness * sounding), weight, out=np.zeros(len(loudness)), where=weight > 0)
    loud = float(np.percentile(smooth[sounding], LOUD_PERCENTILE))
    return np.where(sounding, np.clip(smooth / max(loud, 1e-9), 0.0, 1.0), 0.0)


def melody_texture(melody: Melody, beats_per_bar: int = 4, duration_s: float | None = None) -> Texture:
    """A texture from a melody alone (no song: a live window, a melody built in code): whole beats from
    beat 0 on, `beats_per_bar` to the bar, sounding where the melody's notes sound, loudness from their
    intensity; seconds from the melody's own onsets (the last tempo continues)."""
    notes = ~melody.is_rest
    end_beat = float(np.max(melody.onset_beat + melody.sound_beats))
    beats = np.arange(0.0, max(np.ceil(end_beat - 1e-9), 1.0) + 1.0)
    start = beats_to_seconds(beats, np.concatenate([melody.onset_beat, melody.onset_beat + melody.sound_beats]),
                             np.concatenate([melody.onset_s, melody.onset_s + melody.sound_s]))
    duration = float(max(duration_s or 0.0, melody.onset_s[-1] + melody.sound_s[-1], start[-1]))
    index = np.arange(len(beats))
    n_start = melody.onset_s[notes]
    return _texture(start, beats, index // beats_per_bar, index % beats_per_bar, duration, n_start,
                    n_start + melody.sound_s[notes], melody.intensity[notes] / INTENSITY_MAX, melody.pitch[notes],
                    np.ones(len(n_start), dtype=bool))


def beats_to_seconds(beats: np.ndarray, known_beats: np.ndarray, known_s: np.ndarray) -> np.ndarray:
    """Seconds at `beats` by linear interpolation through known (beat, second) pairs, extended at both
    ends with the nearest known tempo (one beat a second with a single pair)."""
    order = np.argsort(known_beats, kind="stable")
    kb, ks = np.asarray(known_beats)[order], np.asarray(known_s)[order]
    keep = np.concatenate([[True], np.diff(kb) > 1e-9])
    kb, ks = kb[keep], ks[keep]
    if len(kb) == 1:
        return ks[0] + (beats - kb[0])
    # The tempo at each end: over at least a beat (two pairs a hair apart would give any slope).
    a = min(int(np.searchsorted(kb, kb[0] + 1.0)), len(kb) - 1)
    b = max(int(np.searchsorted(kb, kb[-1] - 1.0, side="right")) - 1, 0)
    first = (ks[a] - ks[0]) / (kb[a] - kb[0])
    last = (ks[-1] - ks[b]) / (kb[-1] - kb[b])
    out = np.interp(beats, kb, ks)
    out = np.where(beats < kb[0], ks[0] + (beats - kb[0]) * first, out)
    return np.where(beats > kb[-1], ks[-1] + (beats - kb[-1]) * last, out)
