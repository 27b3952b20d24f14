"""`profiled` streaming: the servo's own time-based profile between a few goals instead of a goal every period.

The trajectory (the compensated goals, ticks) is cut at the plan's key times (merged when closer than
`MIN_PIECE_S`; long pieces cut every `MAX_PIECE_S`), and each piece is cut again where the servo's
profile could not follow it: while the best trapezoid over a piece strays more than
`PIECE_TOLERANCE_DEG` from the trajectory on any joint, the piece is split where it strays most (no
piece shorter than `MIN_PIECE_S` or the rig's control period). A beat's accent — a bump tens of ms
long that a symmetric trapezoid cannot draw — so gets a few short pieces, a slow phrase one long one.

Each piece becomes one command per joint: Goal Position = the trajectory at the piece's end, Profile
Velocity = the piece's duration (ms, time-based profile), Profile Acceleration = the ease time whose
trapezoid best fits (least squares) the trajectory's own progress over the piece (a grid over 0…50 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamixel.models import degrees_to_ticks

MIN_PIECE_S = 0.02
MAX_PIECE_S = 1.0  # longer pieces are cut, so a command (and the Bus Watchdog's keep-alive) comes often
PIECE_TOLERANCE_DEG = 0.5  # how far the servo's trapezoid may stray from the compensated goals (any joint)
MAX_PROFILE_MS = 32767
EASE_FRACTIONS = np.linspace(0.0, 0.5, 11)


@dataclass(frozen=True)
class ProfileCommand:
    """Send at `t_s`: per joint Profile Acceleration (ms), Profile Velocity (ms) and Goal (ticks)."""

    t_s: float
    accel_ms: np.ndarray
    move_ms: np.ndarray
    goal_ticks: np.ndarray


@dataclass(frozen=True)
class _Fit:
    """The best trapezoid over one piece: its ease (fraction of the move), its worst error (ticks, any
    joint) and when (s) that is."""

    ease: float
    worst_ticks: float
    worst_at_s: float


def trapezoid_progress(tau: np.ndarray, ease: float) -> np.ndarray:
    """Progress 0…1 of a time-based trapezoid with acceleration time `ease` (fraction of the move)."""
    if ease <= 0:
        return np.clip(tau, 0.0, 1.0)
    peak = 1.0 / (1.0 - ease)
    a = peak / ease
    tau = np.clip(tau, 0.0, 1.0)
    rising = 0.5 * a * tau**2
    cruising = 0.5 * a * ease**2 + peak * (tau - ease)
    falling = 1.0 - 0.5 * a * (1.0 - tau) ** 2
    return np.where(tau < ease, rising, np.where(tau <= 1.0 - ease, cruising, falling))


def profile_commands(times_s: np.ndarray, ticks: np.ndarray, key_times_s: np.ndarray,
                     tolerance_deg: float = PIECE_TOLERANCE_DEG, period_s: float = 0.0) -> list[ProfileCommand]:
    """Commands for a trajectory (ticks (k, J) at times (k,)) cut at the given key times and wherever a
    piece's trapezoid strays more than `tolerance_deg` from it; no piece shorter than MIN_PIECE_S or
    the rig's control period `period_s` (at most one command a period: a bus sized for dense frames
    carries them)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    ticks = np.asarray(ticks, dtype=np.float64)
    shortest = max(MIN_PIECE_S, period_s)
    cuts = [float(times_s[0])]
    for t in np.sort(key_times_s):
        if t - cuts[-1] >= shortest and t < times_s[-1] - shortest:
            cuts.append(float(t))
    cuts.append(float(times_s[-1]))
    tolerance = float(degrees_to_ticks(tolerance_deg))
    pieces = []
    for start, end in zip(cuts[:-1], cuts[1:], strict=True):
        for part_start, part_end in _split_long(start, end):
            pieces.extend(_pieces(times_s, ticks, part_start, part_end, tolerance, shortest))
    return [_command(start, end, ease, _at(times_s, ticks, end)) for start, end, ease in pieces]


def _pieces(times_s: np.ndarray, ticks: np.ndarray, start: float, end: float, tolerance: float,
            shortest: float) -> list[tuple[float, float, float]]:
    """(start s, end s, ease) of the pieces [start, end] is cut into: split where the trapezoid strays
    most while it strays more than `tolerance` ticks and both halves keep `shortest` (s)."""
    out, todo = [], [(start, end)]
    while todo:
        a, b = todo.pop()
        fit = _fit(times_s, ticks, a, b)
        if fit.worst_ticks <= tolerance or b - a < 2 * shortest:
            out.append((a, b, fit.ease))
            continue
        middle = min(max(fit.worst_at_s, a + shortest), b - shortest)
        todo.extend([(middle, b), (a, middle)])  # the earlier half first
    return out


def _fit(times_s: np.ndarray, ticks: np.ndarray, start: float, end: float) -> _Fit:
    inside = (times_s > start) & (times_s < end)
    first, last = _at(times_s, ticks, start), _at(times_s, ticks, end)
    if not inside.any():
        return _Fit(0.0, 0.0, start)
    t, q = times_s[inside], ticks[inside]
    span = last - first
    tau = (t - start) / (end - start)
    moving = np.abs(span) > 0.5
    fits = [first + np.outer(trapezoid_progress(tau, ease), span) - q for ease in EASE_FRACTIONS]
    best = int(np.argmin([np.sum(e[:, moving] ** 2) for e in fits])) if moving.any() else 0
    error = np.abs(fits[best]).max(axis=1)
    return _Fit(float(EASE_FRACTIONS[best]), float(error.max()), float(t[int(error.argmax())]))


def _at(times_s: np.ndarray, ticks: np.ndarray, t: float) -> np.ndarray:
    return np.array([np.interp(t, times_s, ticks[:, j]) for j in range(ticks.shape[1])])


def _command(start: float, end: float, ease: float, goal: np.ndarray) -> ProfileCommand:
    joints = len(goal)
    move_ms = min(MAX_PROFILE_MS, max(1, round((end - start) * 1000)))
    return ProfileCommand(start, np.full(joints, round(ease * move_ms)), np.full(joints, move_ms),
                          np.rint(goal).astype(np.int64))


def _split_long(start: float, end: float) -> list[tuple[float, float]]:
    """[start, end] (s) in equal parts no longer than MAX_PIECE_S."""
    parts = int(np.ceil((end - start) / MAX_PIECE_S - 1e-9))
    return [(start + (end - start) * k / parts, start + (end - start) * (k + 1) / parts) for k in range(parts)]
