"""Piecewise cubic Bézier paths in time: the one representation of every motion channel.

A `Curves` holds k curves in D dimensions: control points (k, 4, D), start and end times (seconds),
and an easing kind per curve. Position at time t: find the curve, normalise t to tau ∈ [0, 1], map
tau through the curve's easing to a fraction of arc length, and find the Bézier parameter with that
arc length (a per-curve table). Before the first curve, after the last and between a curve's end and
the next one's later start (a hold) the path holds still.
Everything is vectorised over arrays of times; pieces concatenate (`Curves.join`), which is how a live
plan grows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .easing import EasingSet

ARC_SAMPLES = 129  # Bézier parameter samples per curve for the arc-length table
# Chebyshev spacing: dense near both ends, where a short handle makes the parameter speed vanish.
ARC_GRID = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, ARC_SAMPLES))


ARC_BASIS = np.stack([(1 - ARC_GRID) ** 3, 3 * (1 - ARC_GRID) ** 2 * ARC_GRID, 3 * (1 - ARC_GRID) * ARC_GRID**2,
                      ARC_GRID**3], axis=1)  # (ARC_SAMPLES, 4): the Bernstein weights at the grid
ARC_CHUNK = 4096  # curves per block while building the tables (bounds the temporary arrays)
SAMPLE_CHUNK = 16384  # times per block while sampling (likewise)


def _arc_tables(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (k, ARC_SAMPLES) of each curve at the ARC_GRID parameters (callers pass at
    most ARC_CHUNK curves at a time: the samples are (k, ARC_SAMPLES, D) floats meanwhile)."""
    samples = np.einsum("sj,kjd->ksd", ARC_BASIS, points)
    arc = np.zeros((len(points), ARC_SAMPLES))
    np.cumsum(np.linalg.norm(np.diff(samples, axis=1), axis=2), axis=1, out=arc[:, 1:])
    return arc


def _invert_arc(arc: np.ndarray, row: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The Bézier parameters where each curve `row` (into the tables `arc`, (m, ARC_SAMPLES)) has covered
    arc length `target`, by linear interpolation in its (monotone) table. All tables go into one ascending
    array — row r shifted by the lengths of the rows before it, +1 each — so one searchsorted finds every
    entry without gathering a table per sample."""
    widths = arc[:, -1] + 1.0
    shift = np.cumsum(widths) - widths
    flat = (arc + shift[:, None]).ravel()
    first = row * ARC_SAMPLES
    j = np.clip(np.searchsorted(flat, shift[row] + target, side="right") - 1 - first, 0, ARC_SAMPLES - 2)
    a, b = arc[row, j], arc[row, j + 1]  # the last entry at or below the target, and the next
    frac = np.where(b > a, (target - a) / np.where(b > a, b - a, 1.0), 0.0)
    return ARC_GRID[j] + np.clip(frac, 0.0, 1.0) * (ARC_GRID[j + 1] - ARC_GRID[j])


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
    t1: np.ndarray  # (k,) seconds, > t0, and t1[i] <= t0[i + 1] (between them the path holds)
    kinds: np.ndarray  # (k,) index into `easings`
    easings: EasingSet

    def __post_init__(self) -> None:
        # Only the lengths are kept: the arc-length tables are built for the curves a sampling touches,
        # when it touches them (a six-hour song's 10⁵ curves would hold 10⁸ bytes of tables).
        lengths = np.empty(len(self.points))  # (filled block by block: a view of each block's last column
        for start in range(0, len(self.points), ARC_CHUNK):  # kept every whole table alive: 0.4 GB)
            lengths[start : start + ARC_CHUNK] = _arc_tables(self.points[start : start + ARC_CHUNK])[:, -1]
        object.__setattr__(self, "_lengths", lengths)

    @property
    def lengths(self) -> np.ndarray:
        """Arc length of each curve."""
        return self._lengths

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), D) at times t (seconds), SAMPLE_CHUNK times at a time (the temporaries of
        a long song's sampling stay a few MB)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.empty((len(t), self.points.shape[2]))
        for start in range(0, len(t), SAMPLE_CHUNK):
            block = t[start : start + SAMPLE_CHUNK]
            i, s = self._parameters(block)
            out[start : start + SAMPLE_CHUNK] = bezier(self.points[i], s)
        return out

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
        target = progress * self._lengths[i]
        curves, row = np.unique(i, return_inverse=True)  # the tables of the curves touched, ARC_CHUNK at a time
        s = np.empty(len(i))
        for start in range(0, len(curves), ARC_CHUNK):
            chunk = curves[start : start + ARC_CHUNK]
            here = (row >= start) & (row < start + len(chunk))
            s[here] = _invert_arc(_arc_tables(self.points[chunk]), row[here] - start, target[here])
        return s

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

