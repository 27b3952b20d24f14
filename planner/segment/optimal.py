"""The exact least-mean-score segmentation: Dinkelbach's parametric search over a line-breaking DP.

Minimise mean(f(s)) = Σ f(s) / k over all segmentations. For a trial ratio λ, the DP
g(j) = min over allowed segments [i, j) of g(i) + f(i, j) − λ finds F(λ) = min Σ (f(s) − λ) in O(n·L)
(L the longest allowed segment, in entries). F(λ) < 0 exactly when some segmentation has a mean below λ;
so λ ← mean of the DP's segmentation, repeated, decreases strictly to the optimum λ*, where F(λ*) = 0.
It converges in a handful of passes. The segment scores f(i, j) for every allowed segment are computed
vectorised, as a matrix (one row per segment end): once, or for a very long melody block by block in
each pass (`CostRows`).

Allowed segments: see `SegmentLimits` (limits.py).
"""

from __future__ import annotations

import numpy as np

from .limits import SegmentLimits
from .objective import SegmentScorer

COST_BLOCK_CELLS = 1 << 16  # segment scores computed per block of the cost matrix
CACHED_CELLS = 1 << 22  # a cost matrix up to this many cells (32 MB) is kept for every DP pass
MAX_PASSES = 200  # far above what convergence needs (typically 3–8); a guard, not a tuning knob


def optimal_bounds(scorer: SegmentScorer, limits: SegmentLimits | None = None) -> tuple[list[tuple[int, int]], int]:
    """Segments [(start, stop), ...] of least mean score within `limits`, and the DP passes it took."""
    limits = limits or SegmentLimits.none()
    n, min_notes = scorer.size, limits.min_notes
    if n < limits.unsplittable:
        return [(0, n)], 0
    longest = limits.longest(n)
    cost = CostRows(scorer, limits, longest)
    ratio = 1.0  # every f is <= 1, so any segmentation's mean is <= 1
    best: list[tuple[int, int]] | None = None
    for passes in range(1, MAX_PASSES + 1):
        bounds, total = _line_breaking(cost, ratio, longest, min_notes)
        mean = (total + ratio * len(bounds)) / len(bounds)  # Σ f / k of this segmentation
        if best is not None and mean >= ratio - 1e-12 * max(1.0, abs(ratio)):
            return best, passes
        best, ratio = bounds, mean
    return best, MAX_PASSES


class CostRows:
    """cost[j, k] = f([j − longest + k, j)) for k = 0 … longest − min_notes; inf where not allowed — one
    row per segment end j = 0 … n, handed out in blocks of rows (`blocks`).

    A melody of up to CACHED_CELLS cells keeps the whole matrix (built once, used by every DP pass); a
    longer one builds each block again for each pass (a few passes: the same numbers, a little more
    time) instead of holding it — 400,000 notes made a 180 MB matrix, and the peak of a long song's plan.
    """

    def __init__(self, scorer: SegmentScorer, limits: SegmentLimits, longest: int) -> None:
        self.scorer, self.limits, self.longest = scorer, limits, longest
        self.offsets = np.arange(longest - limits.min_notes + 1)
        self.rows = scorer.size + 1
        self.rows_per_block = max(1, COST_BLOCK_CELLS // len(self.offsets))
        cells = self.rows * len(self.offsets)
        self._cached = (np.concatenate([self._block(first) for first in range(0, self.rows, self.rows_per_block)])
                        if cells <= CACHED_CELLS else None)

    @property
    def width(self) -> int:
        return len(self.offsets)

    def blocks(self):
        """(first row, its block of rows) from row 0 to the last, in order."""
        for first in range(0, self.rows, self.rows_per_block):
            if self._cached is not None:
                yield first, self._cached[first : first + self.rows_per_block]
            else:
                yield first, self._block(first)

    def _block(self, first: int) -> np.ndarray:
        stops = np.arange(first, min(first + self.rows_per_block, self.rows))[:, None]
        starts = stops - self.longest + self.offsets[None, :]
        block = np.full((len(stops), len(self.offsets)), np.inf)
        rows, cols = np.nonzero(starts >= 0)
        seg_starts, seg_stops = starts[rows, cols], stops[rows, 0]
        keep = self.limits.allowed(self.scorer, seg_starts, seg_stops)
        block[rows[keep], cols[keep]] = self.scorer.scores(seg_starts[keep], seg_stops[keep])
        return block


def _line_breaking(cost: CostRows, ratio: float, longest: int, min_notes: int) -> tuple[list[tuple[int, int]], float]:
    """Minimise Σ (f(s) − ratio) by DP over segment ends; returns the segments and that minimum."""
    n = cost.rows - 1
    # g[longest + j] = best value of the first j entries; the first `longest` cells pad starts < 0.
    g = np.full(longest + n + 1, np.inf)
    g[longest] = 0.0
    back = np.zeros(n + 1, dtype=np.int64)
    width = cost.width
    for first, block in cost.blocks():
        for j in range(max(first, min_notes), first + len(block)):  # (each row shifted as it is used)
            candidates = g[j : j + width] + (block[j - first] - ratio)  # g(j − longest + k) + f − ratio
            k = int(np.argmin(candidates))
            g[longest + j] = candidates[k]
            back[j] = j - longest + k
    bounds, j = [], n
    while j > 0:
        bounds.append((int(back[j]), j))
        j = int(back[j])
    return bounds[::-1], float(g[longest + n])
