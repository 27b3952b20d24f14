"""Left wrist (paper §5.6.1): stretch outward on long notes, a piano-like lift and drop on staccato notes,
and back toward the rest pose otherwise.

Keys per melody note (seconds, mm):
- every note's onset: the rest pose (after a staccato lift this is the drop: it accelerates and stops
  dead, like a key struck);
- a staccato note: the lift, `lift` mm above rest (less for notes shorter than `lift_full_beats`, in
  proportion), halfway to the next onset, reached with an accelerate-then-stop curve;
- a note sounding at least `long_note` beats: the stretch, `stretch` mm outward (to the character's
  left), reached at 70 % of the note's interval with a smooth ease, then back to rest by the next onset.
"""

from __future__ import annotations

import numpy as np

from ..music import Melody
from ..style import Style

SMOOTH, HIT = 0, 1  # easing kinds used here (index into the plan's left-hand EasingSet)
STRETCH_AT = 0.7  # fraction of the note's interval at which the stretch is reached
LIFT_AT = 0.5  # fraction of the staccato note's interval at which the lift peaks


def left_hand_keys(melody: Melody, style: Style) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times (k,), positions (k, 3), easing kind into each key (k,)) of the left wrist."""
    rest = np.array(style.left_rest, dtype=np.float64)
    stretched = rest + np.array([style.stretch, 0.0, 0.0])
    up = np.array([0.0, style.lift, 0.0])
    notes = np.flatnonzero(~melody.is_rest)
    ends = np.append(melody.onset_s[1:], melody.onset_s[-1] + melody.sound_s[-1])
    times, positions, kinds = [], [], []
    dropping = False
    for i in notes:
        start, interval = melody.onset_s[i], ends[i] - melody.onset_s[i]
        if not times or start > times[-1]:
            times.append(start)
            positions.append(rest)
            kinds.append(HIT if dropping else SMOOTH)
        dropping = False
        if melody.staccato[i] and interval > 0:
            times.append(start + LIFT_AT * interval)
            beats = melody.rhythm_beats[i]
            positions.append(rest + up * min(1.0, beats / style.lift_full_beats))
            kinds.append(HIT)
            dropping = True
        elif melody.sound_beats[i] >= style.long_note and interval > 0:
            times.append(start + STRETCH_AT * interval)
            positions.append(stretched)
            kinds.append(SMOOTH)
    end = float(ends[-1])
    if end > times[-1]:
        times.append(end)
        positions.append(rest)
        kinds.append(HIT if dropping else SMOOTH)
    return np.array(times), np.array(positions), np.array(kinds)
