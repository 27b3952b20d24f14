"""The lead line over time: which track carries the tune in each bar.

Real arrangements pass the tune between instruments (a game soundtrack's "Melody 1/2/3" tracks, a verse
sung by a solo voice, a solo that hands over to strings). The candidates are the pitched tracks whose
melody score (`score_tracks`) is within `LEAD_MARGIN` of the best. Bar by bar:
- the current lead keeps the tune while it has a note in the bar;
- when it stops, the best-scoring candidate that plays (sounds at least `ACTIVE_SHARE` of the bar)
  takes over — but only if it plays for at least `switch_bars` bars in a row (hysteresis: a one-bar fill
  does not take the tune and hand it back); a bar with a few notes before such a run (a pickup) is its;
- a bar in which no candidate plays has no lead (the choreography dances to what sounds there).
A fixed track (`--melody-track`) leads wherever it plays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .roles import TrackRoles
from .song import Song, Track

LEAD_MARGIN = 0.15  # candidates: melody score at least the best's minus this
ACTIVE_SHARE = 0.25  # a track takes over a bar in which its notes sound this share of it
SWITCH_BARS = 2  # default hysteresis: a new lead must play this many bars in a row


@dataclass(frozen=True)
class LeadSpan:
    """Bars [start_bar, stop_bar) — seconds [start_s, end_s) — led by `track` (None: no lead plays)."""

    start_bar: int
    stop_bar: int
    start_s: float
    end_s: float
    track: Track | None

    def record(self) -> dict:
        return {"bars": [self.start_bar, self.stop_bar], "start_s": round(self.start_s, 3),
                "end_s": round(self.end_s, 3), "track": None if self.track is None else self.track.index,
                "name": None if self.track is None else self.track.name}


def bar_bounds(song: Song) -> np.ndarray:
    """Start times (s) of every bar, and the song's end last: (bars + 1,)."""
    starts = song.grid.bar_seconds
    if len(starts) == 0 or starts[0] > 0:
        starts = np.concatenate([[0.0], starts])
    return np.append(starts, max(song.duration_s, float(starts[-1]) + 1e-3))


def bar_activity(track: Track, bounds: np.ndarray) -> np.ndarray:
    """Share of each bar (bounds from `bar_bounds`) in which at least one of the track's notes sounds."""
    start, end = track.notes.start_s, np.maximum(track.notes.end_s, track.notes.start_s)
    # The union of the note intervals, then its overlap with each bar.
    order = np.argsort(start)
    start, end = start[order], np.maximum.accumulate(end[order])
    new = np.concatenate([[True], start[1:] > end[:-1]])
    group = np.cumsum(new) - 1
    u_start = start[new]
    u_end = np.zeros(len(u_start))
    np.maximum.at(u_end, group, end)
    length = u_end - u_start
    before = np.concatenate([[0.0], np.cumsum(length)])  # sounding time before each interval starts
    i = np.searchsorted(u_start, bounds, side="right") - 1  # the last interval starting at or before
    inside = np.where(i >= 0, np.minimum(bounds - u_start[np.maximum(i, 0)], length[np.maximum(i, 0)]), 0.0)
    sounded = before[i + 1] - np.where(i >= 0, length[np.maximum(i, 0)], 0.0) + inside  # up to each bound
    return np.diff(sounded) / np.diff(bounds)


def lead_candidates(roles: list[TrackRoles]) -> list[TrackRoles]:
    """The pitched tracks that may carry the tune, best melody score first."""
    pitched = sorted((r for r in roles if not r.track.is_drum), key=lambda r: -r.scores["melody"])
    if not pitched:
        return []
    best = pitched[0].scores["melody"]
    return [r for r in pitched if r.scores["melody"] >= best - LEAD_MARGIN]


def lead_line(song: Song, roles: list[TrackRoles], fixed: Track | None = None,
              switch_bars: int = SWITCH_BARS) -> tuple[LeadSpan, ...]:
    """Which track leads in each bar, as spans of bars (see the module docstring)."""
    bounds = bar_bounds(song)
    bars = len(bounds) - 1
    candidates = [r.track for r in lead_candidates(roles)] if fixed is None else [fixed]
    if not candidates:
        return (LeadSpan(0, bars, 0.0, float(bounds[-1]), None),)
    activity = np.array([bar_activity(t, bounds) for t in candidates])  # (candidates, bars)
    plays, has_notes = activity >= ACTIVE_SHARE, activity > 0
    run = np.zeros_like(plays, dtype=np.int64)  # bars in a row each candidate plays from each bar on
    for b in range(bars - 1, -1, -1):
        run[:, b] = np.where(plays[:, b], 1 + (run[:, b + 1] if b + 1 < bars else 0), 0)
    need = 1 if fixed is not None else max(1, switch_bars)
    chosen: list[int | None] = []
    current: int | None = None
    for b in range(bars):
        if current is not None and has_notes[current, b]:
            chosen.append(current)
            continue
        after = run[:, b + 1] if b + 1 < bars else np.zeros(len(candidates), dtype=np.int64)
        ready = np.flatnonzero((run[:, b] >= need) | (has_notes[:, b] & (after >= need)))  # (or a pickup)
        current = int(ready[0]) if len(ready) else None  # candidates are best-first
        chosen.append(current)
    spans, start = [], 0
    for b in range(1, bars + 1):
        if b == bars or chosen[b] != chosen[start]:
            who = chosen[start]
            spans.append(LeadSpan(start, b, float(bounds[start]), float(bounds[b]),
                                  None if who is None else candidates[who]))
            start = b
    return tuple(spans)


def lead_notes(spans: tuple[LeadSpan, ...]) -> dict[str, np.ndarray]:
    """The notes of the lead line: each span's track's notes whose onset lies in the span, as arrays
    (pitch, velocity, start_beat, end_beat, level, track index), sorted by onset then pitch (highest first)."""
    parts = []
    for span in spans:
        if span.track is None:
            continue
        n = span.track.notes
        mine = (n.start_s >= span.start_s) & (n.start_s < span.end_s)
        parts.append((n.pitch[mine], n.velocity[mine], n.start_beat[mine], n.end_beat[mine], n.level[mine],
                      np.full(int(mine.sum()), span.track.index)))
    names = ("pitch", "velocity", "start_beat", "end_beat", "level", "track")
    if not parts:
        return {k: np.zeros(0) for k in names}
    columns = {k: np.concatenate([p[i] for p in parts]) for i, k in enumerate(names)}
    order = np.lexsort((-columns["pitch"], columns["start_beat"]))
    return {k: v[order] for k, v in columns.items()}
