"""Make joint trajectories physically feasible without moving the music in time.

Position limits are hard. The plan may ask for more speed than a joint has (its beat accents, which
stop dead, are reshaped before this, by `stop_warp`). Each step keeps key times where they are:

1. **Between beat stops → smaller motion.** The beat keys (where the arm is at rest, on the beat) are
   anchors: they keep their position and time. Each stretch between two anchors is scaled, per joint,
   about a smooth baseline joining its ends, by the largest factor that keeps its speed and
   acceleration within `SPEED_MARGIN` of the limits. Times do not move; the stretch just gets smaller.
2. **Exact pass.** A limiter follows the result sample by sample within speed and acceleration (from
   rest at the start), then the position clamp. Where it had to lag the scaled stretch (a stop it
   could not make in time: it lagged in the stretch's last `STOP_WINDOW_S`), that stretch is scaled
   down further and both steps run again — the exact pass over the reshaped stretches only, until it
   rejoins the last pass (`rerun_stretches`). After it every sample is within all limits (the clamp can
   only shorten a move). A stretch where a joint asks more torque than its servo has (`overloaded`:
   the rig's physics, when MuJoCo is there) is scaled down the same way: gravity eats into the budget
   acceleration has.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

SPEED_MARGIN = 0.9  # step 1 keeps speed and acceleration below this fraction of the limits
ACCEL_WINDOW_S = 0.1  # step 1 judges acceleration over this window
LAG_TOLERANCE_RAD = 0.01  # where the exact pass lags the scaled stretch by more (≈ 0.6°) ...
LAG_SHRINK = 0.7  # ... that stretch is scaled down by this much more, and the passes run again
MAX_LAG_ROUNDS = 5
PROGRESS_EVERY = 8192  # samples between progress calls
STOP_WINDOW_S = 0.2  # the lag that matters is in the last part of a stretch, the stop on its beat


@dataclass(frozen=True)
class Limits:
    """Per joint (J,): position bounds (rad), speed (rad/s) and acceleration (rad/s²)."""

    low: np.ndarray
    high: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray


def make_feasible(
    q: np.ndarray, limits: Limits, dt: float, anchors: np.ndarray | None = None,
    initial_step: np.ndarray | None = None, progress: Callable[[float], None] | None = None,
    overloaded: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, int]:
    """A trajectory within every limit, near q (J, k), with its timing.

    `anchors` are sample indices where the motion is at rest on a key (the beat stops): they stay exactly
    where they are, and each stretch between two anchors is made smaller as far as it must be.
    The motion starts at q[:, 0] at rest, or moving by `initial_step` (rad per sample) when it continues
    a motion already under way (live streaming). Returns the trajectory and the number of stretches that
    were scaled down. `progress` is told the fraction of the samples followed (by pass: a later pass,
    which starts where the first lagging stretch does, counts from there). `overloaded(path, low, high)`
    (J, k bool, for the path clamped to [low, high]; e.g. `rig_model.overload_check`: too much torque;
    after the first round called as `overloaded(path, low, high, changed, last)`, to redo only the
    `changed` spans of samples (first, last) and keep `last` round's answer elsewhere)
    marks more samples to be made smaller: a stretch where a joint is overloaded is scaled down further
    for that joint, as one where it lagged.
    """
    target = _clamp(q, limits)
    anchor_samples = np.asarray(anchors if anchors is not None else [], dtype=np.int64)
    bounds = np.unique(np.r_[0, anchor_samples, target.shape[1] - 1])
    bounds = bounds[(bounds >= 0) & (bounds < target.shape[1])]
    stretches = [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a >= 2]
    extra = np.ones((target.shape[0], len(stretches)))  # further shrinking where the exact pass lagged
    counts = np.zeros(len(stretches), dtype=np.int64)
    x, path = target.copy(), np.empty_like(target)
    redo = list(range(len(stretches)))  # the stretches to (re)shape this round
    stop_samples = max(2, round(STOP_WINDOW_S / dt))
    over: np.ndarray | None = None  # where the path overloads a joint (J, k), as of the last round
    for round_ in range(MAX_LAG_ROUNDS):
        for n in redo:
            a, b = stretches[n]
            entry = initial_step if a == 0 else None  # the first stretch may begin in motion
            x[:, a : b + 1], counts[n] = _shrink_stretch(target[:, a : b + 1], limits, dt, extra[:, n], entry)
        changed = None  # the samples of `path` this round recomputed (None: all of them)
        if round_ == 0:
            limit_path(x, limits, dt, initial_step, progress=progress, out=path)
        else:
            changed = rerun_stretches(x, path, limits, dt, initial_step, stretches, redo)
        redo = []  # (the final clamp is applied per stretch here, and to the whole path at the end)
        if overloaded is not None and round_ < MAX_LAG_ROUNDS - 1:  # (the path clamped to the limits, block by
            # block: no copy of the whole) — again only where the path changed: the rest is as last round
            again = () if changed is None or over is None else (changed, over)
            over = overloaded(path, limits.low, limits.high, *again)
        else:
            over = None
        for n, (a, b) in enumerate(stretches):
            c = max(a, b - stop_samples)  # only the approach to the anchor: where a late stop shows
            worse = np.abs(_clamp(path[:, c : b + 1], limits) - x[:, c : b + 1]).max(axis=1) > LAG_TOLERANCE_RAD
            if over is not None:
                worse |= over[:, a : b + 1].any(axis=1)
            if worse.any():
                extra[worse, n] *= LAG_SHRINK
                redo.append(n)
        if not redo:
            break
    return _clamp(path, limits, out=path), int(counts.sum())


def rerun_stretches(x: np.ndarray, path: np.ndarray, limits: Limits, dt: float, initial_step: np.ndarray | None,
                    stretches: list[tuple[int, int]], reshaped: list[int]) -> list[tuple[int, int]]:
    """The exact pass again over the reshaped stretches of `x` only: from each one's start, stretch by
    stretch, until at a stretch's end the joints are exactly where, and moving exactly as, last round's
    `path` had them — from there to the next reshaped stretch nothing would change. `path` is updated
    in place and is the same, sample for sample (to rounding: a restart takes its step as a difference of
    two positions), as a pass over the whole of `x`. On the 37 real songs onto upper-body-8 the reruns
    follow 253,000 samples instead of 560,000 (the whole rest of the song after the first reshaped stretch).
    Returns the spans of samples recomputed, (first, last) inclusive: outside them `path` is unchanged."""
    ends = [b for _, b in stretches]
    spans: list[tuple[int, int]] = []
    last = path.shape[1] - 1
    done = -1  # recomputed through this sample
    for n in sorted(reshaped):
        if stretches[n][1] <= done:
            continue  # already recomputed, with its new shape, by the rerun of an earlier stretch
        start, m = max(stretches[n][0] - 1, done, 0), n  # the pass goes on from the state at `start` (right)
        while True:
            end = ends[m] if m < len(ends) else last
            if end <= start:
                break
            old = path[:, end].copy(), path[:, end] - path[:, end - 1]
            if start == 0:
                limit_path(x[:, : end + 1], limits, dt, initial_step, out=path[:, : end + 1])
            else:
                limit_path(x[:, start : end + 1], limits, dt, path[:, start] - path[:, start - 1],
                           start=path[:, start], out=path[:, start : end + 1])
            spans.append((start, end))
            done = start = end
            m += 1
            if m > len(ends) or not _differs(path, end, old):
                break
    return spans


def _differs(path: np.ndarray, k: int, old: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether the joints' position or step at sample k differ from `old` (position, step)."""
    return not (np.array_equal(path[:, k], old[0]) and np.array_equal(path[:, k] - path[:, k - 1], old[1]))


def _clamp(x: np.ndarray, limits: Limits, out: np.ndarray | None = None) -> np.ndarray:
    return np.clip(x, limits.low[:, None], limits.high[:, None], out=out)


def _shrink_stretch(
    x: np.ndarray, limits: Limits, dt: float, extra: np.ndarray | None = None,
    entry_step: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Scale one stretch (J, m) between two anchors about a smooth baseline through its end points.

    The baseline b(t) moves from the first to the last sample with a smoothstep (at rest at both ends;
    with `entry_step`, rad per sample, a cubic Hermite that starts at that speed: a stretch entered in
    motion); x' = b + s·(x − b) with one factor s per joint, the largest that keeps speed and
    acceleration within `SPEED_MARGIN` of the limits. End points and their speeds are kept; the
    excursions in between shrink.
    """
    m = x.shape[1]
    u = np.linspace(0.0, 1.0, m)
    base = x[:, :1] + (x[:, -1:] - x[:, :1]) * (3 * u * u - 2 * u**3)
    if entry_step is not None:
        base = base + (np.asarray(entry_step)[:, None] * (m - 1)) * (u**3 - 2 * u * u + u)
    dev = x - base
    v_dev, v_base = np.gradient(dev, dt, axis=1), np.gradient(base, dt, axis=1)
    a_dev, a_base = _windowed_acceleration(v_dev, dt), _windowed_acceleration(v_base, dt)
    v_room = SPEED_MARGIN * limits.speed[:, None] - np.abs(v_base)
    a_room = SPEED_MARGIN * limits.acceleration[:, None] - np.abs(a_base)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny deviations: huge, fine ratios
        s_v = np.where(np.abs(v_dev) > 1e-12, v_room / np.abs(v_dev), np.inf)
        s_a = np.where(np.abs(a_dev) > 1e-12, a_room / np.abs(a_dev), np.inf)
    scale = np.clip(np.minimum(s_v.min(axis=1), s_a.min(axis=1)), 0.0, 1.0)
    if extra is not None:
        scale = scale * extra
    return base + scale[:, None] * dev, int(np.sum(scale < 1.0))


def _windowed_acceleration(v: np.ndarray, dt: float) -> np.ndarray:
    """Acceleration as the change of velocity across ±ACCEL_WINDOW_S / 2: a kink in the plan's speed
    (which the exact pass follows within a few samples) does not shrink a whole stretch."""
    n = max(1, round(ACCEL_WINDOW_S / dt / 2))
    padded = np.pad(v, ((0, 0), (n, n)), mode="edge")
    return (padded[:, 2 * n :] - padded[:, : -2 * n]) / (2 * n * dt)


def within_limits(q: np.ndarray, limits: Limits, dt: float, initial_step: np.ndarray | None = None) -> bool:
    """Whether q (J, k), entered moving by `initial_step` (rad per sample; None: at rest), is already
    within every position, speed and acceleration limit (then it is its own best follower)."""
    first = np.zeros((q.shape[0], 1)) if initial_step is None else np.asarray(initial_step, dtype=np.float64)[:, None]
    steps = np.diff(q, axis=1, prepend=q[:, :1] - first)
    return bool(np.all(q >= limits.low[:, None]) and np.all(q <= limits.high[:, None])
                and np.all(np.abs(steps) <= (limits.speed * dt)[:, None])
                and np.all(np.abs(np.diff(steps, axis=1)) <= (limits.acceleration * dt * dt)[:, None]))


def limit_path(q: np.ndarray, limits: Limits, dt: float, initial_step: np.ndarray | None = None,
               start: np.ndarray | None = None, progress: Callable[[float], None] | None = None,
               out: np.ndarray | None = None) -> np.ndarray:
    """Follow q (J, k) sample by sample as closely as speed and acceleration allow, from q[:, 0] (or
    `start`) at rest (or moving by `initial_step` rad per sample), never so fast toward a position limit
    that it could not brake before it. Written into `out` when given (it may be a view)."""
    out = np.empty_like(q) if out is None else out
    out[:, 0] = q[:, 0] if start is None else start
    step = np.zeros(q.shape[0]) if initial_step is None else np.asarray(initial_step, dtype=np.float64)
    v, a = limits.speed * dt, limits.acceleration * dt * dt  # per sample, worked out once
    position = out[:, 0].copy()
    for k in range(1, q.shape[1]):  # retargeting's hot loop
        if progress is not None and k % PROGRESS_EVERY == 0:
            progress(k / q.shape[1])
        step = _step(position, step, q[:, k], v, a, limits.low, limits.high)
        position += step
        out[:, k] = position
    return out


def limited_step(position: np.ndarray, step: np.ndarray, target: np.ndarray, limits: Limits, dt: float) -> np.ndarray:
    """The next step (rad per sample) from `position`, moving by `step`, toward `target`, within the speed
    and acceleration limits and leaving room to brake before a position limit."""
    return _step(position, step, target, limits.speed * dt, limits.acceleration * dt * dt, limits.low, limits.high)


def _step(position: np.ndarray, step: np.ndarray, target: np.ndarray, v: np.ndarray, a: np.ndarray,
          low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """`limited_step` with the limits per sample: speed `v`, acceleration `a` (rad per sample, per sample²)."""
    # A step s still lets the joint brake (s − a, s − 2a, …, at most s²/2a more) before a limit d
    # away while s + s²/2a ≤ d.
    room_up = a * (np.sqrt(1 + 2 * np.maximum(high - position, 0.0) / a) - 1)
    room_down = a * (np.sqrt(1 + 2 * np.maximum(position - low, 0.0) / a) - 1)
    wanted = np.minimum(np.maximum(target - position, -room_down), room_up)
    return np.minimum(np.maximum(np.minimum(np.maximum(wanted, step - a), step + a), -v), v)


def stop_warp(times: np.ndarray, beats: np.ndarray, braking_s: np.ndarray) -> np.ndarray:
    """Plan times to sample at control times `times` so that every beat's dead stop becomes a braking of
    `braking_s` seconds that ends exactly on the beat.

    In [beat − τ, beat] the plan's time runs as beat − τ + τ·g(x), x ∈ [0, 1], g(x) = x + x² − x³:
    g(0) = 0, g'(0) = 1 (no jump in speed), g(1) = 1, g'(1) = 0 (at rest on the beat), and the braking
    is −4·v/τ at the end. The path is not changed, only how fast it is followed near each beat.
    """
    times = np.asarray(times, dtype=np.float64)
    warped = times.copy()
    beats, braking_s = np.asarray(beats, dtype=np.float64), np.asarray(braking_s, dtype=np.float64)
    first = np.searchsorted(times, beats - braking_s, side="right")  # times > beat − τ (times ascending)
    last = np.searchsorted(times, beats, side="left")  # times < beat
    for beat, tau, a, b in zip(beats, braking_s, first, last, strict=True):
        if tau <= 0 or b <= a:
            continue
        x = (times[a:b] - (beat - tau)) / tau
        warped[a:b] = beat - tau + tau * (x + x * x - x**3)
    return warped
