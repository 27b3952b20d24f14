"""Repeated motifs: the same run of notes — the same intervals and the same rhythm, at any transposition
— heard again later in the melody.

A motif is `length` consecutive notes (rests skipped, groove entries not counted); two runs are the same
motif when their pitch steps (semitones) and onset steps (in sixteenths of a beat) are equal. Each group
keeps its occurrences that do not overlap, first one first.
"""

from __future__ import annotations

import numpy as np

from .melody import Melody

MOTIF_NOTES = 8  # notes in a motif (two bars of quavers in 4/4; long enough not to repeat by chance)
RHYTHM_GRID = 16  # onset steps are compared in sixteenths of a beat


def motif_groups(melody: Melody, notes: np.ndarray | None = None, length: int = MOTIF_NOTES) -> list[list[np.ndarray]]:
    """Every motif heard at least twice: for each, the entry indices (length,) of each occurrence in order.
    `notes`: which entries count as notes (default: every entry that is not a rest)."""
    index = np.flatnonzero(~melody.is_rest if notes is None else notes)
    if len(index) < 2 * length:
        return []
    pitch_steps = np.diff(melody.pitch[index])
    onset_steps = np.round(np.diff(melody.onset_beat[index]) * RHYTHM_GRID).astype(np.int64)
    found: dict[bytes, list[int]] = {}
    for a in range(len(index) - length + 1):
        key = pitch_steps[a : a + length - 1].tobytes() + onset_steps[a : a + length - 1].tobytes()
        starts = found.setdefault(key, [])
        if not starts or a >= starts[-1] + length:
            starts.append(a)
    return [[index[a : a + length] for a in starts] for starts in found.values() if len(starts) > 1]
