"""The exact least-mean-score segmentation: Dinkelbach's parametric search over a line-breaking DP.

Minimise mean(f(s)) = Σ f(s) / k over all segmentations. For a trial ratio λ, the DP
g(j) = min over allowed segments [i, j) of g(i) + f(i, j) − λ finds F(λ) = min Σ (f(s) − λ) in O(n·L)
(L the longest allowed segment, in entries). F(λ) < 0 exactly when some segmentation has a mean below λ;
so λ ← mean of the DP's segmentation, repeated, decreases strictly to the optimum λ*, where F(λ*) = 0.
It converges in a handful of passes. The segment scores f(i, j) for every allowed segment are computed
once, vectorised, as a matrix (one row per segment end).

Allowed segments: see `SegmentLimits` (limits.py).
"""

from __future__ import annotations

import numpy as np

from .limits import SegmentLimits
from .objective import SegmentScorer

COST_BLOCK_CELLS = 1 << 16  # segment scores computed per block while building the cost matrix
MAX_PASSES = 200  # far above what convergence needs (typically 3–8); a guard, not a tuning knob


def optimal_bounds(scorer: SegmentScorer, limits: SegmentLimits | None = None) -> tuple[list[tuple[int, int]], int]:
    """Segments [(start, stop), ...] of least mean score within `limits`, and the DP passes it took."""
    limits = limits or SegmentLimits.none()
    n, min_notes = scorer.size, limits.min_notes
    if n < limits.unsplittable:
        return [(0, n)], 0
    longest = limits.longest(n)
    cost = _cost_matrix(scorer, limits, longest)
    ratio = 1.0  # every f is <= 1, so any segmentation's mean is <= 1
    best: list[tuple[int, int]] | None = None
    for passes in range(1, MAX_PASSES + 1):
        bounds, total = _line_breaking(cost, ratio, longest, min_notes)
        mean = (total + ratio * len(bounds)) / len(bounds)  # Σ f / k of this segmentation
        if best is not None and mean >= ratio - 1e-12 * max(1.0, abs(ratio)):
            return best, passes
        best, ratio = bounds, mean
    return best, MAX_PASSES


def _cost_matrix(scorer: SegmentScorer, limits: SegmentLimits, longest: int) -> np.ndarray:
    """cost[j, k] = f([j − longest + k, j)) for k = 0 … longest − min_notes; inf where not allowed.

    Built in blocks of rows so the temporaries stay small next to the matrix itself.
    """
    n = scorer.size
    offsets = np.arange(longest - limits.min_notes + 1)
    cost = np.full((n + 1, len(offsets)), np.inf)
    rows_per_block = max(1, COST_BLOCK_CELLS // len(offsets))
    for first in range(0, n + 1, rows_per_block):
        stops = np.arange(first, min(first + rows_per_block, n + 1))[:, None]
        starts = stops - longest + offsets[None, :]
        rows, cols = np.nonzero(starts >= 0)
        seg_starts, seg_stops = starts[rows, cols], stops[rows, 0]
        keep = limits.allowed(scorer, seg_starts, seg_stops)
        cost[first + rows[keep], cols[keep]] = scorer.scores(seg_starts[keep], seg_stops[keep])
    return cost


def _line_breaking(
    cost: np.ndarray, ratio: float, longest: int, min_notes: int
) -> tuple[list[tuple[int, int]], float]:
    """Minimise Σ (f(s) − ratio) by DP over segment ends; returns the segments and that minimum."""
    n = cost.shape[0] - 1
    # g[longest + j] = best value of the first j entries; the first `longest` cells pad starts < 0.
    g = np.full(longest + n + 1, np.inf)
    g[longest] = 0.0
    back = np.zeros(n + 1, dtype=np.int64)
    width = cost.shape[1]
    shifted = cost - ratio
    for j in range(min_notes, n + 1):
        candidates = g[j : j + width] + shifted[j]  # g(j − longest + k) + f − ratio
        k = int(np.argmin(candidates))
        g[longest + j] = candidates[k]
        back[j] = j - longest + k
    bounds, j = [], n
    while j > 0:
        bounds.append((int(back[j]), j))
        j = int(back[j])
    return bounds[::-1], float(g[longest + n])
