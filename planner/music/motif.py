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


def repeated_passages(melody: Melody, notes: np.ndarray | None = None, length: int = MOTIF_NOTES
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every repeat as a whole passage: (the first hearing's entries, the repeat's entries), in the
    repeat's time order. Overlapping motif windows that repeat at the same distance merge into one
    passage (a repeated 16-note phrase is one passage, not nine 8-note motifs); a passage that would
    overlap its own repeat (a figure repeated back to back within itself) is left out."""
    index = np.flatnonzero(~melody.is_rest if notes is None else notes)
    position = {int(e): k for k, e in enumerate(index)}
    starts: dict[int, list[int]] = {}  # distance in notes → first-hearing window starts (note numbers)
    for occurrences in motif_groups(melody, notes, length):
        first = position[int(occurrences[0][0])]
        for repeat in occurrences[1:]:
            starts.setdefault(position[int(repeat[0])] - first, []).append(first)
    passages = []
    for distance, firsts in starts.items():
        firsts = sorted(set(firsts))
        run_start = previous = firsts[0]
        for a in [*firsts[1:], None]:
            if a is not None and a == previous + 1:
                previous = a
                continue
            count = previous - run_start + length
            if distance >= count:
                first = index[run_start : run_start + count]
                passages.append((first, index[run_start + distance : run_start + distance + count]))
            if a is not None:
                run_start = previous = a
    return sorted(passages, key=lambda pair: int(pair[1][0]))
