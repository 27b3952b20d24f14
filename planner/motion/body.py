"""Waist sway and head nod (paper §5.6.2, Fig. 10–12): rotations only, alternating sides on long beats.

For each entry: a beat note of at least `sway_min_beats` beats plans a return from the current angle
to rest over the beats accumulated since the last sway (Fig. 11), then a rotation to
intensity/120 · amplitude · direction over the note (Fig. 12), and flips the direction; other entries
accumulate their beats. With nothing accumulated the rotation starts from the current angle, so the
curve never jumps. After the last sway the angle returns to rest by the end.
The head uses the same algorithm with `nod` instead of `swing`.
"""

from __future__ import annotations

import numpy as np

from ..music import Melody
from ..music.melody import INTENSITY_MAX

RETURN, SWING = 0, 1  # easing kinds (index into the plan's body EasingSet)


def sway_keys(melody: Melody, min_beats: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times (k,), unit angles (k,) in [−1, 1], easing kind into each key (k,)); multiply by the amplitude."""
    ends = np.append(melody.onset_s[1:], melody.onset_s[-1] + melody.sound_s[-1])
    times, angles, kinds = [float(melody.onset_s[0])], [0.0], [RETURN]
    direction = 1.0
    sways = np.flatnonzero(melody.is_beat & ~melody.is_rest & (melody.rhythm_beats >= min_beats))
    for i in sways:
        start, end = float(melody.onset_s[i]), float(ends[i])
        if start > times[-1]:  # beats accumulated since the last sway: return to rest (or stay there)
            times.append(start)
            angles.append(0.0)
            kinds.append(RETURN)
        if end > times[-1]:
            times.append(end)
            angles.append(float(np.clip(melody.intensity[i] / INTENSITY_MAX, 0.0, 1.0)) * direction)
            kinds.append(SWING)
            direction = -direction
    final = float(ends[-1])
    if final > times[-1] or len(times) == 1:
        times.append(max(final, times[-1] + 1e-3))
        angles.append(0.0)
        kinds.append(RETURN)
    return np.array(times), np.array(angles), np.array(kinds)
