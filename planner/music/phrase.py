"""Phrase ends: where a melodic phrase closes.

A note ends a phrase when a rest of at least REST_BEATS follows it, when it sounds at least LONG_BEATS
and twice the melody's median note, when it is the last note of the melody, or when it returns to the
tonic (taken as the pitch class of the melody's last note, where songs end) by a step and holds at
least CADENCE_BEATS on a strong beat (a cadence).
"""

from __future__ import annotations

import numpy as np

from .melody import Melody

REST_BEATS = 1.0
LONG_BEATS = 2.0
CADENCE_BEATS = 1.5


def phrase_ends(melody: Melody, notes: np.ndarray | None = None, strong: np.ndarray | None = None) -> np.ndarray:
    """Which entries end a phrase (see the module docstring). `notes`: the entries that count as notes
    (default: every entry not a rest); `strong`: which entries fall on a strong beat (default: its beats)."""
    notes = ~melody.is_rest if notes is None else notes
    strong = melody.is_beat if strong is None else strong
    ends = np.zeros(len(melody), dtype=bool)
    index = np.flatnonzero(notes)
    if len(index) == 0:
        return ends
    following_rest = np.zeros(len(melody), dtype=bool)
    following_rest[:-1] = melody.is_rest[1:] & (melody.sound_beats[1:] >= REST_BEATS)
    median = float(np.median(melody.sound_beats[index]))
    long = melody.sound_beats >= max(LONG_BEATS, 2 * median)
    tonic = melody.pitch[index[-1]] % 12
    step = np.zeros(len(melody), dtype=bool)
    step[index[1:]] = np.abs(np.diff(melody.pitch[index])) <= 2
    cadence = (melody.pitch % 12 == tonic) & strong & (melody.sound_beats >= CADENCE_BEATS) & step
    ends[index] = (following_rest | long | cadence)[index]
    ends[index[-1]] = True
    return ends
