"""Dancing where the lead does not play: the groove of the other tracks fills the lead's long rests.

Where the lead line rests at least `groove_gap_beats` beats and music still sounds (an intro, an
interlude, a verse on a track that is no candidate), every beat that sounds becomes a groove entry: a
note at the beat, lasting to the next beat (or the lead's return), whose pitch is the bass's (the lowest
pitch sounding there, moved by octaves next to the lead's mean pitch) and whose intensity is the
texture's loudness. The right hand then marks the groove with the paper's own keys and curves; its size
is `groove` of the lead's (`dynamics.motion_size`). Only real silence is left as rests.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..music import Melody
from ..music.melody import INTENSITY_MAX, NO_VOICE, melody_from_notes
from ..music.texture import Texture, beats_to_seconds
from ..style import Style

GROOVE_VOICE = -2  # `Melody.voice` of a groove entry


def is_groove(melody: Melody) -> np.ndarray:
    """Which entries are groove entries (added here, not the lead's)."""
    return np.zeros(len(melody), dtype=bool) if melody.voice is None else melody.voice == GROOVE_VOICE


def is_lead_note(melody: Melody) -> np.ndarray:
    """Which entries are the lead's own notes (not rests, not groove entries)."""
    return ~melody.is_rest & ~is_groove(melody)


def with_groove(melody: Melody, texture: Texture, style: Style) -> Melody:
    """The melody with groove entries in its long rests that sound (unchanged when `groove` is 0, when
    there is none to add, or when groove entries were added already)."""
    if style.groove <= 0 or is_groove(melody).any():
        return melody
    notes = ~melody.is_rest
    onset_b, sound_b = melody.onset_beat[notes], melody.sound_beats[notes]
    gap_start = np.concatenate([[-np.inf], onset_b + sound_b])  # in beats: before the first note, between, after
    gap_end = np.concatenate([onset_b, [np.inf]])
    beats = texture.start_beat
    period_b = np.diff(np.append(beats, beats[-1] + 1.0))
    gap = np.clip(np.searchsorted(gap_end, beats, side="right"), 0, len(gap_end) - 1)  # the gap each beat is in
    long_gap = (gap_end - np.maximum(gap_start, beats[0])) >= style.groove_gap_beats
    inside = (beats >= gap_start[gap] - 1e-9) & (beats < gap_end[gap] - 1e-6)
    chosen = np.flatnonzero(texture.sounding & inside & long_gap[gap])
    if len(chosen) == 0:
        return melody
    mean_pitch = float(np.mean(melody.pitch[notes])) if notes.any() else 60.0
    low = texture.low_pitch[chosen]
    pitch = np.where(low >= 0, low + 12 * np.round((mean_pitch - low) / 12.0), round(mean_pitch)).astype(np.int64)
    velocity = np.clip(np.round(127 * texture.loudness[chosen]), 1, 127)
    start = beats[chosen]
    end = np.minimum(start + period_b[chosen], gap_end[gap[chosen]])
    lead_voice = melody.voice[notes] if melody.voice is not None else np.zeros(int(notes.sum()), dtype=np.int64)
    all_pitch = np.concatenate([melody.pitch[notes], pitch])
    all_start = np.concatenate([onset_b, start])
    order = np.lexsort((-all_pitch, all_start))
    columns = [np.concatenate(pair)[order] for pair in (
        (melody.pitch[notes], pitch), (melody.intensity[notes] * 127 / INTENSITY_MAX, velocity),
        (onset_b, start), (onset_b + sound_b, end), (lead_voice, np.full(len(chosen), GROOVE_VOICE)))]

    known_beats = np.concatenate([melody.onset_beat, melody.onset_beat + melody.sound_beats, texture.start_beat])
    known_s = np.concatenate([melody.onset_s, melody.onset_s + melody.sound_s, texture.start_s])

    def seconds_at(b: np.ndarray) -> np.ndarray:  # exact at the lead's onsets and ends, and at every beat
        return beats_to_seconds(np.asarray(b, dtype=np.float64), known_beats, known_s)

    filled = melody_from_notes(*columns[:4], seconds_at, melody.rhythm, melody.options, melody.track, columns[4])
    groove = filled.voice == GROOVE_VOICE
    on_beat = np.isin(np.round(filled.onset_beat, 6), np.round(beats, 6))
    voice = np.where(filled.is_rest, NO_VOICE, filled.voice) if melody.voice is not None or groove.any() else None
    return dataclasses.replace(filled, is_beat=filled.is_beat | (groove & on_beat), voice=voice, lead=melody.lead)
