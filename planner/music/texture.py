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

from .song import Song

MIN_SOUND_S = 0.1  # a drum hit (often one tick long) sounds at least this long
STRONG_WEIGHT = 0.6  # metrical weight of the beat that halves an even bar (beat 3 of 4/4)
WEAK_WEIGHT = 0.35  # metrical weight of every other beat (the downbeat's is 1)
SMOOTH_BEATS = 4  # loudness is smoothed over about this many beats (a bar of 4/4) for the energy
LOUD_PERCENTILE = 90  # the song's "loud" level: energy 1 at or above this percentile of its beats


@dataclass(frozen=True)
class Texture:
    """Per metrical beat i (from `start_s[i]` to `start_s[i + 1]`, the last to the song's end).

    start_s: beat times (s); period_s: beat lengths (s); bar: bar number of each beat (0 = first bar);
    in_bar: beat number within its bar (0 = downbeat); bar_beats: beats in that bar; sounding: anything
    sounds during the beat; loudness: RMS note loudness in [0, 1] (0 when silent); onsets: note onsets in
    the beat (all tracks); energy: loudness smoothed over about a bar, relative to the song's loud level,
    in [0, 1]; duration_s: the song's length.
    """

    start_s: np.ndarray
    period_s: np.ndarray
    bar: np.ndarray
    in_bar: np.ndarray
    bar_beats: np.ndarray
    sounding: np.ndarray
    loudness: np.ndarray
    onsets: np.ndarray
    energy: np.ndarray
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
        return np.clip(np.searchsorted(self.start_s, np.asarray(t_s, dtype=np.float64), side="right") - 1,
                       0, len(self) - 1)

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
    if start[0] > 0:  # (the grid starts at tick 0; kept safe for grids that do not)
        start, bar_start = np.concatenate([[0.0], start]), np.concatenate([[True], bar_start])
    bar_start[0] = True
    end = np.append(start[1:], max(song.duration_s, start[-1] + 1e-3))
    bar = np.cumsum(bar_start) - 1
    first_of_bar = np.flatnonzero(bar_start)
    in_bar = np.arange(len(start)) - first_of_bar[bar]
    bar_beats = np.bincount(bar)[bar]
    notes = [t.notes for t in song.note_tracks]
    n_start = np.concatenate([n.start_s for n in notes])
    n_end = np.maximum(np.concatenate([n.end_s for n in notes]), n_start + MIN_SOUND_S)
    amplitude = np.concatenate([n.velocity / 127.0 * n.level for n in notes])
    sounding, loudness = _sound_per_beat(start, end, n_start, n_end, amplitude)
    onsets = np.bincount(np.clip(np.searchsorted(start, np.unique(n_start), side="right") - 1, 0, len(start) - 1),
                         minlength=len(start))
    return Texture(start, end - start, bar, in_bar, bar_beats, sounding, loudness, onsets,
                   relative_energy(loudness, sounding), float(song.duration_s))


def _sound_per_beat(start: np.ndarray, end: np.ndarray, n_start: np.ndarray, n_end: np.ndarray,
                    amplitude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(anything sounds, RMS amplitude weighted by overlap) for each beat span [start, end)."""
    first = np.clip(np.searchsorted(start, n_start, side="right") - 1, 0, len(start) - 1)
    last = np.clip(np.searchsorted(start, n_end, side="left") - 1, 0, len(start) - 1)
    spans = np.maximum(last - first + 1, 1)
    index = np.repeat(np.arange(len(n_start)), spans)
    beat = np.repeat(first, spans) + (np.arange(len(index)) - np.repeat(np.cumsum(spans) - spans, spans))
    overlap = np.minimum(n_end[index], end[beat]) - np.maximum(n_start[index], start[beat])
    keep = overlap > 0
    index, beat, overlap = index[keep], beat[keep], overlap[keep]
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
    weight = np.convolve(sounding.astype(float), kernel, mode="same")
    smooth = np.divide(np.convolve(loudness * sounding, kernel, mode="same"), weight,
                       out=np.zeros(len(loudness)), where=weight > 0)
    loud = float(np.percentile(smooth[sounding], LOUD_PERCENTILE))
    return np.where(sounding, np.clip(smooth / max(loud, 1e-9), 0.0, 1.0), 0.0)
