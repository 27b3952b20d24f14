"""The paper's segmentation (Fig. 2): bottom-up interval DP over [i, j), O(n³) time, O(n²) memory.

T[i, j] starts as the score of notes i..j-1 as one segment; for each split point `mid` keeping at least
`min_notes` on both sides, the candidate is the segment-count-weighted mean (k1·T1 + k2·T2)/(k1 + k2),
taken when it is <= T[i, j] (so among equal candidates the last split point wins, as in the paper's
loop). All intervals of one length are independent, so each length is one vectorised step.
This is the reference method: it does not always find the least mean score (see optimal.py).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .limits import SegmentLimits
from .objective import SegmentScorer

PAPER_MAX_ENTRIES = 3000  # the paper's O(n²)-memory table: 3000 entries ≈ 150 MB, minutes of work


def paper_bounds(scorer: SegmentScorer, limits: SegmentLimits | None = None,
                 progress: Callable[[float], None] | None = None) -> list[tuple[int, int]]:
    """Segments [(start, stop), ...] chosen by the paper's interval DP; with `limits`, an interval the
    limits do not allow as one segment starts at infinity (it must be split). `progress` is called with
    the fraction of the work done (it grows as length × intervals of that length)."""
    limits = limits or SegmentLimits.none()
    n, min_notes = scorer.size, limits.min_notes
    if n < limits.unsplittable:
        return [(0, n)]
    best = np.full((n + 1, n + 1), np.inf)
    count = np.ones((n + 1, n + 1), dtype=np.int32)
    split = np.full((n + 1, n + 1), -1, dtype=np.int32)
    for i in range(n):
        stops = np.arange(i + 1, n + 1)
        starts = np.full(len(stops), i)
        best[i, i + 1 :] = np.where(limits.allowed(scorer, starts, stops), scorer.scores(starts, stops), np.inf)

    for length in range(2 * min_notes, n + 1):
        if progress is not None:
            progress(1.0 - (1.0 - length / n) ** 2 * (1.0 + 2.0 * length / n))  # ∫ of the work (n − L)·L
        starts = np.arange(n - length + 1)[:, None]
        stops = starts + length
        mids = starts + np.arange(min_notes, length - min_notes + 1)[None, :]
        k1, k2 = count[starts, mids], count[mids, stops]
        values = (k1 * best[starts, mids] + k2 * best[mids, stops]) / (k1 + k2)
        last = values.shape[1] - 1 - np.argmin(values[:, ::-1], axis=1)  # the last minimum
        rows = np.arange(len(last))
        value = values[rows, last]
        take = value <= best[starts[:, 0], stops[:, 0]]
        i, j, m = starts[take, 0], stops[take, 0], mids[rows[take], last[take]]
        best[i, j] = value[take]
        split[i, j] = m
        count[i, j] = k1[rows[take], last[take]] + k2[rows[take], last[take]]

    bounds, pending = [], [(0, n)]
    while pending:
        i, j = pending.pop()
        if split[i, j] < 0:
            bounds.append((i, j))
        else:
            pending += [(int(split[i, j]), j), (i, int(split[i, j]))]
    return sorted(bounds)
