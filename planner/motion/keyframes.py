"""Straight-line keyframe paths: timed keys joined by straight Bézier segments with an easing each.

Used by the left hand and the body/head angles, whose paths are sequences of poses, not drawn curves.
"""

from __future__ import annotations

import numpy as np

from .curves import Curves
from .easing import EasingSet


def keyframe_curves(times: np.ndarray, values: np.ndarray, kinds: np.ndarray, easings: EasingSet) -> Curves:
    """Curves through values (k, D) at strictly increasing times (k,); kinds[i] eases the move into key i.

    A single key gives one still curve lasting a millisecond, so every path can be sampled.
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
    if len(times) == 1:
        times = np.array([times[0], times[0] + 1e-3])
        values = np.vstack([values, values])
        kinds = np.array([0, kinds[0]])
    if np.any(np.diff(times) <= 0):
        raise ValueError("keyframe times must increase strictly")
    start, end = values[:-1], values[1:]
    points = np.stack([start, start + (end - start) / 3, start + 2 * (end - start) / 3, end], axis=1)
    return Curves(points, times[:-1], times[1:], np.asarray(kinds[1:], dtype=np.int64), easings)
