"""Speed functions (paper §5.4): cubic easing curves mapping normalised time to normalised progress.

An easing is given by its two inner control points (x1, y1, x2, y2) with x in [0, 1], as in CSS
`cubic-bezier`: the curve from (0, 0) to (1, 1). Slope = speed relative to the curve's mean speed:
y1/x1 at the start, (1 − y2)/(1 − x2) at the end. Evaluated from a dense monotone table (error < 1e-6).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

LINEAR = (1.0 / 3.0, 1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0)  # uniform speed
_TABLE_SIZE = 4097


class Easing:
    """One easing curve, evaluated vectorised: `progress(tau)` and `rate(tau)` (d progress / d tau)."""

    def __init__(self, points: tuple[float, float, float, float]) -> None:
        x1, y1, x2, y2 = (float(v) for v in points)
        if not (0 <= x1 <= 1 and 0 <= x2 <= 1):
            raise ValueError(f"easing x control points must be in [0, 1] (got {points})")
        self.points = (x1, y1, x2, y2)
        s = np.linspace(0.0, 1.0, _TABLE_SIZE)
        self._x = _bezier1(s, x1, x2)
        self._y = _bezier1(s, y1, y2)
        self.start_rate = y1 / x1 if x1 > 0 else (0.0 if y1 == 0 else np.inf)
        self.end_rate = (1 - y2) / (1 - x2) if x2 < 1 else (0.0 if y2 == 1 else np.inf)

    def progress(self, tau: np.ndarray) -> np.ndarray:
        """Fraction of the way along the curve at normalised time tau ∈ [0, 1]."""
        return np.interp(np.clip(tau, 0.0, 1.0), self._x, self._y)


def _bezier1(s: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """1-D cubic Bézier from 0 to 1 with inner points p1, p2."""
    u = 1.0 - s
    return 3 * u * u * s * p1 + 3 * u * s * s * p2 + s**3


class EasingSet:
    """Several easings indexed by kind, evaluated together: `progress(kinds, tau)`."""

    def __init__(self, easings: list[Easing]) -> None:
        self.easings = easings

    def progress(self, kinds: np.ndarray, tau: np.ndarray) -> np.ndarray:
        out = np.empty(np.shape(tau))
        for k, easing in enumerate(self.easings):
            at = kinds == k
            if np.any(at):
                out[at] = easing.progress(tau[at])
        return out


@lru_cache(maxsize=64)
def easing(points: tuple[float, float, float, float]) -> Easing:
    """The Easing of these control points, built once (its table is read-only)."""
    return Easing(points)
