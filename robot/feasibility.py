"""Make joint trajectories physically feasible without moving the music in time.

Position limits are hard. The plan may ask for more speed than a joint has (its beat accents, which
stop dead, are reshaped before this, by `stop_warp`). Each step keeps key times where they are:

1. **Speed → smaller motion.** Where a joint would move or accelerate faster than `SPEED_MARGIN` of its
   limits (acceleration scales with the size of a motion too), that
   stretch of motion (widened by `ENVELOPE_S`) is scaled down about its own mean by one constant, with
   smooth tapers at its ends; repeated until the speed fits. Times do not move and stops stay stops;
   the stretch just gets smaller.
2. **Exact pass.** A limiter follows the result sample by sample within speed and acceleration (from
   rest at the start), then the position clamp. After it every sample is within all limits (the clamp
   can only shorten a move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

SPEED_MARGIN = 0.9  # step 1 scales toward this fraction of the speed limit, leaving room for step 2
SPEED_DONE = 0.95  # ... and stops once every sample is below this fraction
ENVELOPE_S = 0.5  # margin and taper of a scaled stretch, seconds
MAX_ROUNDS = 8


@dataclass(frozen=True)
class Limits:
    """Per joint (J,): position bounds (rad), speed (rad/s) and acceleration (rad/s²)."""

    low: np.ndarray
    high: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray


def make_feasible(q: np.ndarray, limits: Limits, dt: float) -> tuple[np.ndarray, int]:
    """A trajectory within every limit, near q (J, k) and with its timing; also the scaling rounds used."""
    x = _clamp(q, limits)
    rounds = 0
    if x.shape[1] >= 3:
        for rounds in range(1, MAX_ROUNDS + 1):  # noqa: B007
            speed = np.abs(np.gradient(x, dt, axis=1))
            acceleration = np.abs(np.gradient(np.gradient(x, dt, axis=1), dt, axis=1))
            if np.all(speed <= SPEED_DONE * limits.speed[:, None]) and np.all(
                acceleration <= SPEED_DONE * limits.acceleration[:, None]
            ):
                rounds -= 1
                break
            scale = np.minimum(SPEED_MARGIN * limits.speed[:, None] / np.maximum(speed, 1e-12),
                               SPEED_MARGIN * limits.acceleration[:, None] / np.maximum(acceleration, 1e-12))
            x = _clamp(_shrink(x, np.minimum(1.0, scale), dt), limits)
    return _clamp(_limit(x, limits, dt), limits), rounds


def _clamp(x: np.ndarray, limits: Limits) -> np.ndarray:
    return np.clip(x, limits.low[:, None], limits.high[:, None])


def _moving_min(x: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return x.copy()
    pad = width // 2
    padded = np.pad(x, ((0, 0), (pad, width - 1 - pad)), mode="edge")
    return sliding_window_view(padded, width, axis=1).min(axis=2)


def _shrink(x: np.ndarray, scale: np.ndarray, dt: float) -> np.ndarray:
    """Scale each too-fast stretch of x (scale < 1) about its own constant centre.

    A stretch is a run of samples needing scale < 1, widened by `ENVELOPE_S`. Inside it the motion is
    multiplied by the stretch's smallest scale, about the stretch's mean, with a raised-cosine taper of
    `ENVELOPE_S` at each end back to 1 — so samples outside are untouched, and inside (past the tapers)
    every velocity is scaled by the same constant: stops stay stops, at the same times.
    """
    widen = max(1, round(ENVELOPE_S / dt))
    out = x.copy()
    for j in range(x.shape[0]):
        need = _moving_min(scale[j : j + 1], 2 * widen + 1)[0] < 1.0
        edges = np.flatnonzero(np.diff(np.r_[0, need.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            smallest = float(scale[j, a:b].min())
            centre = float(x[j, a:b].mean())
            taper = min(widen, (b - a) // 2)
            envelope = np.full(b - a, smallest)
            if taper > 0:
                ramp = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, taper + 2)[1:-1])  # 0 → 1, ends excluded
                envelope[:taper] = 1.0 - (1.0 - smallest) * ramp
                envelope[-taper:] = 1.0 - (1.0 - smallest) * ramp[::-1]
            out[j, a:b] = centre + envelope * (x[j, a:b] - centre)
    return out


def _limit(q: np.ndarray, limits: Limits, dt: float) -> np.ndarray:
    """Follow q sample by sample as closely as speed and acceleration allow, starting from rest, never
    moving so fast toward a position limit that it could not brake before it."""
    v, a = limits.speed * dt, limits.acceleration * dt * dt
    out = np.empty_like(q)
    out[:, 0] = q[:, 0]
    step = np.zeros(q.shape[0])
    for k in range(1, q.shape[1]):
        # A step s still lets the joint brake (s − a, s − 2a, …, at most s²/2a more) before a limit d
        # away while s + s²/2a ≤ d.
        room_up = a * (np.sqrt(1 + 2 * np.maximum(limits.high - out[:, k - 1], 0.0) / a) - 1)
        room_down = a * (np.sqrt(1 + 2 * np.maximum(out[:, k - 1] - limits.low, 0.0) / a) - 1)
        wanted = np.clip(q[:, k] - out[:, k - 1], -room_down, room_up)
        step = np.clip(np.clip(wanted, step - a, step + a), -v, v)
        out[:, k] = out[:, k - 1] + step
    return out


def stop_warp(times: np.ndarray, beats: np.ndarray, braking_s: np.ndarray) -> np.ndarray:
    """Plan times to sample at control times `times` so that every beat's dead stop becomes a braking of
    `braking_s` seconds that ends exactly on the beat.

    In [beat − τ, beat] the plan's time runs as beat − τ + τ·g(x), x ∈ [0, 1], g(x) = x + x² − x³:
    g(0) = 0, g'(0) = 1 (no jump in speed), g(1) = 1, g'(1) = 0 (at rest on the beat), and the braking
    is −4·v/τ at the end. The path is not changed, only how fast it is followed near each beat.
    """
    warped = np.asarray(times, dtype=np.float64).copy()
    for beat, tau in zip(beats, braking_s, strict=True):
        if tau <= 0:
            continue
        inside = (times > beat - tau) & (times < beat)
        x = (times[inside] - (beat - tau)) / tau
        warped[inside] = beat - tau + tau * (x + x * x - x**3)
    return warped
