"""Melody configuration (paper-spec §1): a melody track → notes `[pitch, rhythm, intensity, isBeat]` + rests.

Decisions (each a field of `MelodyOptions`):
- polyphony: skyline — onsets closer than `chord_beats` form one onset, whose highest pitch is kept;
- `rhythm` is the inter-onset interval to the next melody event, in beats; the sounding length is kept
  separately (`sound_beats`);
- a gap of at least `rest_beats` between a note's end and the next onset becomes a rest entry;
- a note is staccato when it sounds less than `staccato_ratio` of the interval to the next note;
- `intensity` = MIDI velocity · 120 / 127;
- `isBeat`: a rhythm onset lies within ±min(`beat_tolerance_beats` beats, `beat_tolerance_s`) of the
  note's onset. Rhythm onsets come from a track (for a drum track: kick and snare hits, the instruments
  that carry the beat, else every hit) or, with no rhythm track, from the beat grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SongError
from .song import BEAT_CARRYING_DRUMS, Song, Track

INTENSITY_MAX = 120.0  # the paper's intensity range is 0–120
REST_PITCH = -1
NO_VOICE = -1  # `Melody.voice` of a rest


@dataclass(frozen=True)
class MelodyOptions:
    """Parameters of melody extraction (units in the names)."""

    rest_beats: float = 0.25
    beat_tolerance_beats: float = 0.125
    beat_tolerance_s: float = 0.060
    chord_beats: float = 1.0 / 32.0
    staccato_ratio: float = 0.5
    min_note_beats: float = 1.0 / 64.0  # a zero-length note still lasts this long

    def __post_init__(self) -> None:
        for name in ("rest_beats", "beat_tolerance_beats", "beat_tolerance_s", "chord_beats", "min_note_beats"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MelodyOptions.{name} must be > 0")
        if not 0 < self.staccato_ratio <= 1:
            raise ValueError("MelodyOptions.staccato_ratio must be in (0, 1]")


@dataclass(frozen=True)
class RhythmSource:
    """Where isBeat comes from: a track's onsets, or the song's beat grid."""

    kind: str  # "track" or "grid"
    onsets_s: np.ndarray
    track: Track | None = None
    detail: str = ""

    def describe(self) -> str:
        if self.track is None:
            return "beat grid"
        return f"{self.track.label()}" + (f" ({self.detail})" if self.detail else "")


@dataclass(frozen=True)
class Melody:
    """The melody as parallel arrays, one entry per note or rest, in time order.

    pitch: MIDI note number (REST_PITCH for rests); rhythm_beats: inter-onset interval to the next entry
    (beats, > 0); intensity: 0–120; is_beat / is_rest / staccato: flags; onset_s / onset_beat: when the
    entry starts; sound_beats / sound_s: how long it sounds (for a rest, the gap).
    """

    pitch: np.ndarray
    rhythm_beats: np.ndarray
    intensity: np.ndarray
    is_beat: np.ndarray
    is_rest: np.ndarray
    staccato: np.ndarray
    onset_s: np.ndarray
    onset_beat: np.ndarray
    sound_beats: np.ndarray
    sound_s: np.ndarray
    track: Track | None  # None for a live melody
    rhythm: RhythmSource
    options: MelodyOptions = field(default_factory=MelodyOptions)
    voice: np.ndarray | None = None
    lead: tuple = ()

    def __len__(self) -> int:
        return len(self.pitch)

    def entries(self, start: int, stop: int | None = None) -> Melody:
        """The entries [start, stop) as a Melody of their own (same track, rhythm source and options)."""
        import dataclasses

        arrays = {f.name: getattr(self, f.name)[start:stop] for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        return dataclasses.replace(self, **arrays)

    @property
    def note_count(self) -> int:
        return int(np.count_nonzero(~self.is_rest))

    @property
    def beat_count(self) -> int:
        return int(np.count_nonzero(self.is_beat))

    def records(self) -> list[dict[str, Any]]:
        """One plain dict per entry (for JSON and tables)."""
        out = []
        for i in range(len(self)):
            rest = bool(self.is_rest[i])
            out.append(
                {
                    "kind": "rest" if rest else "note",
                    "pitch": None if rest else int(self.pitch[i]),
                    "rhythm_beats": round(float(self.rhythm_beats[i]), 6),
                    "intensity": round(float(self.intensity[i]), 3),
                    "is_beat": bool(self.is_beat[i]),
                    "staccato": bool(self.staccato[i]),
                    "onset_s": round(float(self.onset_s[i]), 6),
                    "onset_beat": round(float(self.onset_beat[i]), 6),
                    "sound_beats": round(float(self.sound_beats[i]), 6),
                    **({} if self.voice is None or rest else {"track": int(self.voice[i])}),
                }
            )
        return out


def rhythm_from_track(track: Track) -> RhythmSource:
    """Rhythm onsets of a track: every onset, or for drums the kick and snare hits when it has any."""
    notes = track.notes
    if track.is_drum:
        carrying = np.isin(notes.pitch, BEAT_CARRYING_DRUMS)
        if carrying.any():
            return RhythmSource("track", np.unique(notes.start_s[carrying]), track, "drums: kick and snare")
        return RhythmSource("track", np.unique(notes.start_s), track, "drums: every hit")
    return RhythmSource("track", np.unique(notes.start_s), track, "every onset")


def rhythm_from_grid(song: Song) -> RhythmSource:
    return RhythmSource("grid", song.grid.seconds.copy())


def extract_melody(
    song: Song, track: Track, rhythm: RhythmSource, options: MelodyOptions | None = None
) -> Melody:
    """Build the melody configuration of `track`, with isBeat from `rhythm`."""
    if track.note_count == 0:
        raise SongError(song.source, f"melody {track.label()} has no notes")
    notes = track.notes
    return melody_from_notes(notes.pitch, notes.velocity, notes.start_beat, notes.end_beat, song.seconds_at_beats,
                             rhythm, options, track)


def melody_from_notes(
    pitch: np.ndarray,
    velocity: np.ndarray,
    start_beat: np.ndarray,
    end_beat: np.ndarray,
    seconds_at: Callable[[np.ndarray], np.ndarray],
    rhythm: RhythmSource,
    options: MelodyOptions | None = None,
    track: Track | None = None,
    voice: np.ndarray | None = None,
) -> Melody:
    """The melody configuration of notes given in beats (sorted by onset, then pitch highest first, at least
    one); `seconds_at` maps beats to seconds (a song's tempo map, or a live beat clock); `voice`, when
    given, is each note's track index (kept for the notes the skyline keeps)."""
    opt = options or MelodyOptions()
    # Skyline: group onsets within chord_beats of each other, keep the highest pitch of each group.
    group = np.concatenate([[0], np.cumsum(np.diff(start_beat) > opt.chord_beats)])
    first = np.flatnonzero(np.concatenate([[True], group[1:] != group[:-1]]))
    group_end = np.append(first[1:], len(group))
    top = np.array([s + int(np.argmax(pitch[s:e])) for s, e in zip(first, group_end, strict=True)])
    pitch, velocity = np.asarray(pitch)[top], np.asarray(velocity)[top]
    voices = None if voice is None else np.asarray(voice, dtype=np.int64)[top]

    onset_b = np.asarray(start_beat, dtype=np.float64)[first]
    end_b = np.asarray(end_beat, dtype=np.float64)[top]
    next_onset_b = np.append(onset_b[1:], np.inf)
    sound_b = np.maximum(np.minimum(end_b, next_onset_b) - onset_b, 0.0)
    ioi_b = next_onset_b - onset_b
    n = len(onset_b)
    has_rest = (ioi_b - sound_b) >= opt.rest_beats
    has_rest[-1] = False
    note_rhythm = np.where(has_rest, np.maximum(sound_b, opt.min_note_beats), ioi_b)
    note_rhythm[-1] = max(sound_b[-1], opt.min_note_beats)
    staccato = np.zeros(n, dtype=bool)
    staccato[:-1] = sound_b[:-1] < opt.staccato_ratio * ioi_b[:-1]

    # Interleave notes and rests: each note at 2i, its following rest (if any) at 2i+1.
    rest_onset_b = onset_b + note_rhythm
    slots = np.empty(2 * n, dtype=bool)
    slots[0::2], slots[1::2] = True, has_rest
    is_rest = np.zeros(2 * n, dtype=bool)
    is_rest[1::2] = True
    is_rest = is_rest[slots]

    def interleave(note_values: np.ndarray, rest_values: np.ndarray) -> np.ndarray:
        both = np.empty(2 * n, dtype=np.result_type(note_values, rest_values))
        both[0::2], both[1::2] = note_values, rest_values
        return both[slots]

    onset_beat = interleave(onset_b, rest_onset_b)
    rhythm_b = interleave(note_rhythm, next_onset_b - rest_onset_b)
    sound_beats = interleave(sound_b, next_onset_b - rest_onset_b)
    onset_s = seconds_at(onset_beat)
    sound_s = seconds_at(onset_beat + sound_beats) - onset_s
    pitch_all = interleave(pitch, np.full(n, REST_PITCH))
    intensity = interleave(velocity * INTENSITY_MAX / 127.0, np.zeros(n))
    staccato_all = interleave(staccato, np.zeros(n, dtype=bool))

    tolerance_s = np.minimum(seconds_at(onset_beat + opt.beat_tolerance_beats) - onset_s, opt.beat_tolerance_s)
    is_beat = _coincides(onset_s, tolerance_s, rhythm.onsets_s) & ~is_rest
    return Melody(
        pitch=pitch_all.astype(np.int64),
        rhythm_beats=rhythm_b,
        intensity=intensity,
        is_beat=is_beat,
        is_rest=is_rest,
        staccato=staccato_all,
        onset_s=onset_s,
        onset_beat=onset_beat,
        sound_beats=sound_beats,
        sound_s=sound_s,
        track=track,
        rhythm=rhythm,
        options=opt,
        voice=None if voices is None else interleave(voices, np.full(n, NO_VOICE)),
    )


def _coincides(onset_s: np.ndarray, tolerance_s: np.ndarray, rhythm_s: np.ndarray) -> np.ndarray:
    """True where a rhythm onset lies within the tolerance (s) of each melody onset."""
    if len(rhythm_s) == 0:
        return np.zeros(len(onset_s), dtype=bool)
    rhythm_s = np.sort(rhythm_s)
    right = np.clip(np.searchsorted(rhythm_s, onset_s), 0, len(rhythm_s) - 1)
    left = np.clip(right - 1, 0, len(rhythm_s) - 1)
    nearest = np.minimum(np.abs(rhythm_s[right] - onset_s), np.abs(rhythm_s[left] - onset_s))
    return nearest <= tolerance_s + 1e-9
