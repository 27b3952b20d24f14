"""Profiled streaming's pieces (robot/perform/profiled.py): cut at the keys and wherever the servo's
trapezoid would stray from the compensated goals; on the physical twin the servos then arrive on the beat."""

import dataclasses

import numpy as np
import pytest
from midi_dancer.robot.dynamixel.models import degrees_to_ticks
from midi_dancer.robot.perform.profiled import (
    MAX_PIECE_S,
    MIN_PIECE_S,
    PIECE_TOLERANCE_DEG,
    profile_commands,
    trapezoid_progress,
)
from midi_dancer.robot.rig.feedforward import compensated_frames

from tests.helpers import demo_dance

KEYS_ONLY = 1e9


def goal_curve(commands, times_s, start_ticks):
    """The goals (ticks, k × J) the servos' time-based profiles draw from the commands (each starts at
    the goal before it), sampled at `times_s` inside the commands' span."""
    out = np.empty((len(times_s), len(start_ticks)))
    before = np.asarray(start_ticks, dtype=np.float64)
    ends = [c.t_s for c in commands[1:]] + [np.inf]
    for command, end in zip(commands, ends, strict=True):
        inside = (times_s >= command.t_s) & (times_s <= end)
        move_s = command.move_ms[0] / 1000.0
        tau = (times_s[inside] - command.t_s) / move_s
        ease = command.accel_ms[0] / command.move_ms[0]
        out[inside] = before + np.outer(trapezoid_progress(tau, ease), command.goal_ticks - before)
        before = command.goal_ticks.astype(np.float64)
    return out


def test_a_bump_between_two_keys_gets_pieces_of_its_own():
    """A 60-ms bump between two keys at the same pose — a beat's accent — is invisible to the keys
    (one trapezoid from a pose to itself); the pieces follow it within the tolerance."""
    t = np.arange(0, 1.0001, 0.005)
    bump = 100.0 * np.exp(-(((t - 0.5) / 0.05) ** 2))  # ticks: 8.8° at its peak, 0.1 s wide
    ticks = np.stack([2048 + bump, np.full_like(t, 1000.0)], axis=1)
    keys = np.array([0.0, 1.0])
    keys_only = profile_commands(t, ticks, keys, KEYS_ONLY)
    assert len(keys_only) == 1 and np.abs(goal_curve(keys_only, t, ticks[0]) - ticks).max() > 90
    commands = profile_commands(t, ticks, keys)
    error = np.abs(goal_curve(commands, t, ticks[0]) - ticks).max()
    assert error <= degrees_to_ticks(PIECE_TOLERANCE_DEG) + 0.5, error
    assert 3 <= len(commands) <= 20
    assert all(c.move_ms[0] >= MIN_PIECE_S * 1000 - 1 for c in commands)


def test_no_piece_is_shorter_than_the_rigs_control_period():
    """At most one command a control period (a bus sized for dense frames carries them): at 10 Hz the
    bump's pieces are 0.1 s or longer."""
    t = np.arange(0, 1.0001, 0.005)
    ticks = np.stack([2048 + 100.0 * np.exp(-(((t - 0.5) / 0.05) ** 2))], axis=1)
    commands = profile_commands(t, ticks, np.array([0.0, 0.45, 0.47, 1.0]), period_s=0.1)
    assert len(commands) >= 3 and all(c.move_ms[0] >= 99 for c in commands), [c.move_ms[0] for c in commands]


def test_a_steady_move_stays_one_piece_a_key():
    """A move the trapezoid draws exactly is not cut again: one command per key."""
    t = np.arange(0, 1.6001, 0.01)
    progress = np.concatenate([trapezoid_progress(t[t < 0.8] / 0.8, 0.3),
                               1 + trapezoid_progress((t[t >= 0.8] - 0.8) / 0.8, 0.3)])
    ticks = np.stack([1000 + 800 * progress, 3000 - 400 * progress], axis=1)
    commands = profile_commands(t, ticks, np.array([0.0, 0.8]))
    assert [round(c.t_s, 3) for c in commands] == [0.0, 0.8]
    assert [int(c.accel_ms[0]) for c in commands] == [240, 240]  # the ease found: 30 % of 800 ms


def test_no_piece_is_longer_than_a_second():
    """A still pose gets a command every MAX_PIECE_S (the Bus Watchdog's keep-alive)."""
    t = np.arange(0, 3.0001, 0.01)
    commands = profile_commands(t, np.full((len(t), 2), 2048.0), np.array([0.0]))
    assert [round(c.t_s, 3) for c in commands] == [0.0, 1.0, 2.0]
    assert all(c.move_ms[0] <= MAX_PIECE_S * 1000 for c in commands)


@pytest.fixture(scope="module")
def demo():
    """(rig, plan, trajectory) of the bundled song's first 12 s on upper-body-8, `model` compensation."""
    rig, plan, trajectory = demo_dance(12.0)
    return dataclasses.replace(rig, compensation="model"), plan, trajectory


def test_a_songs_goals_are_drawn_within_the_tolerance_by_far_fewer_commands_than_frames(demo):
    rig, plan, trajectory = demo
    frames, _ = compensated_frames(rig, trajectory, profiled=True, compensate=False)
    commands = profile_commands(trajectory.times_s, frames, plan.key_times_s)
    times = trajectory.times_s
    drawn = goal_curve(commands, times, frames[0])
    starts = np.array([c.t_s for c in commands])
    piece = np.searchsorted(starts, times, side="right") - 1
    lengths = np.diff(np.append(starts, times[-1]))
    long_enough = lengths[piece] >= 2 * MIN_PIECE_S  # a piece too short to cut again may stray
    error = np.abs(drawn - frames).max(axis=1)
    assert error[long_enough].max() <= degrees_to_ticks(PIECE_TOLERANCE_DEG) + 0.5
    assert len(commands) < len(frames) / 4


def test_profiled_streaming_brings_the_twin_onto_the_beat(demo):
    """On the physical twin with `model` compensation, pieces at the keys only come to the beats late
    or short of them; the pieces perform sends arrive on the beat (the dense goal: p95 ≤ 15 ms)."""
    pytest.importorskip("mujoco")
    from devtools.replay import replay_profiled, tracking_figures

    rig, plan, trajectory = demo
    frames, how = compensated_frames(rig, trajectory, profiled=True)
    assert how.name == "model"

    def arrival(tolerance_deg):
        commands = profile_commands(trajectory.times_s, frames, plan.key_times_s, tolerance_deg)
        t, angles = replay_profiled(rig, commands, physics=True, start_ticks=frames[0])
        return tracking_figures(rig, trajectory, np.asarray(plan.beat_times), t, angles)

    before, after = arrival(KEYS_ONLY), arrival(PIECE_TOLERANCE_DEG)
    assert before["arrival_error_p95_ms"] > 30
    assert after["arrival_beats"] >= 5 and after["arrival_arrived"] >= 0.95
    assert after["arrival_error_p95_ms"] <= 15.0, after
