"""Piecewise cubic Bézier paths in time: the one representation of every motion channel.

A `Curves` holds k curves in D dimensions: control points (k, 4, D), start and end times (seconds),
and an easing kind per curve. Position at time t: find the curve, normalise t to tau ∈ [0, 1], map
tau through the curve's easing to a fraction of arc length, and find the Bézier parameter with that
arc length (a per-curve table). Before the first curve and after the last the path holds still.
Everything is vectorised over arrays of times; pieces concatenate (`Curves.join`), which is how a live
plan grows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.motion.easing import EasingSet

ARC_SAMPLES = 129  # Bézier parameter samples per curve for the arc-length table
# Chebyshev spacing: dense near both ends, where a short handle makes the parameter speed vanish.
ARC_GRID = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, ARC_SAMPLES))


def bezier(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of cubic Béziers: points (k, 4, D), parameters s (k,) → (k, D)."""
    s = s[:, None]
    u = 1.0 - s
    return (u**3) * points[:, 0] + 3 * u * u * s * points[:, 1] + 3 * u * s * s * points[:, 2] + s**3 * points[:, 3]


@dataclass(frozen=True)
class Curves:
    """k timed cubic Bézier curves in D dimensions (see module docstring)."""

    points: np.ndarray  # (k, 4, D)
    t0: np.ndarray  # (k,) seconds
    t1: np.ndarray  # (k,) seconds, > t0, and t1[i] == t0[i + 1]
    kinds: np.ndarray  # (k,) index into `easings`
    easings: EasingSet

    def __post_init__(self) -> None:
        k = len(self.t0)
        samples = bezier(np.repeat(self.points, ARC_SAMPLES, axis=0), np.tile(ARC_GRID, k)).reshape(k, ARC_SAMPLES, -1)
        steps = np.linalg.norm(np.diff(samples, axis=1), axis=2)
        arc = np.concatenate([np.zeros((k, 1)), np.cumsum(steps, axis=1)], axis=1)
        object.__setattr__(self, "_arc", arc)

    @property
    def lengths(self) -> np.ndarray:
        """Arc length of each curve."""
        return self._arc[:, -1]

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), D) at times t (seconds)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        i, s = self._parameters(t)
        return bezier(self.points[i], s)

    def velocity(self, t: np.ndarray, dt: float = 1e-4) -> np.ndarray:
        """Velocity (len(t), D) per second by a central difference inside each curve."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        i = self._curve_index(t)
        lo = np.maximum(t - dt, self.t0[i])
        hi = np.minimum(t + dt, self.t1[i])
        before, after = self._sample_in(i, lo), self._sample_in(i, hi)
        return (after - before) / np.maximum(hi - lo, 1e-12)[:, None]

    def _curve_index(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.t1, t, side="left"), 0, len(self.t0) - 1)

    def _sample_in(self, i: np.ndarray, t: np.ndarray) -> np.ndarray:
        return bezier(self.points[i], self._arc_parameter(i, t))

    def _parameters(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = self._curve_index(t)
        return i, self._arc_parameter(i, t)

    def _arc_parameter(self, i: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The Bézier parameter of curve i at time t, after easing and arc-length mapping."""
        span = self.t1[i] - self.t0[i]
        tau = np.clip((t - self.t0[i]) / span, 0.0, 1.0)
        progress = self.easings.progress(self.kinds[i], tau)
        arc = self._arc[i]
        target = progress * arc[:, -1]
        # Invert the (monotone) arc-length table of each curve by linear interpolation.
        j = _rowwise_search(arc, target)
        rows = np.arange(len(i))
        a, b = arc[rows, j], arc[rows, j + 1]
        frac = np.where(b > a, (target - a) / np.where(b > a, b - a, 1.0), 0.0)
        return ARC_GRID[j] + np.clip(frac, 0.0, 1.0) * (ARC_GRID[j + 1] - ARC_GRID[j])

    @staticmethod
    def join(pieces: list[Curves]) -> Curves:
        """One Curves from consecutive pieces that share the same easings."""
        return Curves(
            points=np.concatenate([p.points for p in pieces]),
            t0=np.concatenate([p.t0 for p in pieces]),
            t1=np.concatenate([p.t1 for p in pieces]),
            kinds=np.concatenate([p.kinds for p in pieces]),
            easings=pieces[0].easings,
        )


def _rowwise_search(table: np.ndarray, values: np.ndarray) -> np.ndarray:
    """For each row, the index j with table[j] <= value < table[j + 1] (clipped), vectorised."""
    j = (table[:, 1:-1] <= values[:, None]).sum(axis=1)
    return np.clip(j, 0, table.shape[1] - 2)
