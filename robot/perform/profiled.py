"""`profiled` streaming: at each key, the servo's own time-based profile instead of a goal every period.

The trajectory is cut at the plan's key times (merged when closer than `MIN_MOVE_S`, and long pieces
cut every `MAX_PIECE_S`); each piece
becomes one command per joint: Goal Position = the trajectory at the piece's end, Profile Velocity =
the piece's duration (ms, time-based profile), Profile Acceleration = the ease time whose trapezoid
best fits the trajectory's own progress over the piece (a grid over 0…50 % of the move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_MOVE_S = 0.06
MAX_PIECE_S = 1.0  # longer pieces are cut, so a command (and the Bus Watchdog's keep-alive) comes often
MAX_PROFILE_MS = 32767
EASE_FRACTIONS = np.linspace(0.0, 0.5, 11)


@dataclass(frozen=True)
class ProfileCommand:
    """Send at `t_s`: per joint Profile Acceleration (ms), Profile Velocity (ms) and Goal (ticks)."""

    t_s: float
    accel_ms: np.ndarray
    move_ms: np.ndarray
    goal_ticks: np.ndarray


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


def profile_commands(times_s: np.ndarray, ticks: np.ndarray, key_times_s: np.ndarray) -> list[ProfileCommand]:
    """Commands for a trajectory (ticks (k, J) at times (k,)) cut at the given key times."""
    cuts = [times_s[0]]
    for t in np.sort(key_times_s):
        if t - cuts[-1] >= MIN_MOVE_S and t < times_s[-1]:
            cuts.append(float(t))
    cuts.append(float(times_s[-1]))
    cuts = _split_long(cuts)
    commands = []
    for start, end in zip(cuts[:-1], cuts[1:], strict=True):
        inside = (times_s >= start) & (times_s <= end)
        q = ticks[inside].astype(np.float64)
        first = np.array([np.interp(start, times_s, ticks[:, j]) for j in range(ticks.shape[1])])
        last = np.array([np.interp(end, times_s, ticks[:, j]) for j in range(ticks.shape[1])])
        span = last - first
        tau = (times_s[inside] - start) / (end - start)
        moving = np.abs(span) > 0.5
        best, best_error = 0.0, np.inf
        for ease in EASE_FRACTIONS:
            model = first + np.outer(trapezoid_progress(tau, ease), span)
            error = float(np.sum((model - q)[:, moving] ** 2)) if moving.any() else 0.0
            if error < best_error:
                best, best_error = float(ease), error
        move_ms = min(MAX_PROFILE_MS, max(1, round((end - start) * 1000)))
        accel_ms = round(best * move_ms)
        commands.append(ProfileCommand(start, np.full(ticks.shape[1], accel_ms), np.full(ticks.shape[1], move_ms),
                                       np.rint(last).astype(np.int64)))
    return commands


def _split_long(cuts: list[float]) -> list[float]:
    out = [cuts[0]]
    for end in cuts[1:]:
        pieces = int(np.ceil((end - out[-1]) / MAX_PIECE_S - 1e-9))
        start = out[-1]
        out.extend(start + (end - start) * k / pieces for k in range(1, pieces + 1))
    return out
