"""Dense or profiled streaming replayed on a simulated rig in simulated time (no clock, no pty): what the
servos do with a performance's frames, in seconds of CPU instead of the song's length.

The servos are set up as `DynamixelBus.configure` sets them (time-based profile; one control period long
for dense frames, each command's own for profiled ones), start at the first frame's pose, and each
frame's Goal Positions are written at its time; the true shafts are read at 1 kHz. Used by tests and by
design work on the tracking compensation (robot/feedforward.py, bench/profiled_keys.py); the real-time
path (pty, SDK, deadlines) is what `perform --sim` measures.
"""

from __future__ import annotations

import numpy as np
from midi_dancer.robot.dynamixel.control_table import (
    DRIVE_MODE,
    GOAL_POSITION,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    TIME_BASED_PROFILE,
    TORQUE_ENABLE,
)
from midi_dancer.robot.perform.analysis import beat_arrival, fidelity_deg, wrist_path
from midi_dancer.robot.perform.profiled import ProfileCommand
from midi_dancer.robot.rig import Rig
from midi_dancer.robot.rig.trajectory import JointTrajectory
from midi_dancer.robot.sim.server import simulated_bus


def replay_dense(rig: Rig, times_s: np.ndarray, frames: np.ndarray, physics: bool,
                 tail_s: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """(times s, true angles rad (k, J)) at 1 kHz of the rig's servos given `frames` (ticks, len(times) × J)."""
    period_ms = max(1, round(1000.0 / rig.control_hz))
    return _replay(rig, times_s, frames, [None] * len(times_s), physics, period_ms, tail_s)


def replay_profiled(rig: Rig, commands: list[ProfileCommand], physics: bool, variant: int | None = None,
                    tail_s: float = 0.3, start_ticks: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(times s, true angles rad (k, J)) at 1 kHz of the rig's servos (with `variant`, of that twin
    variant's) given profiled streaming's commands (robot/perform/profiled.py): each one's Profile
    Acceleration, Profile Velocity and Goal at its time. The servos start at `start_ticks` (perform's
    start ramp ends at the first frame), else at the first command's goal."""
    times = np.array([c.t_s for c in commands])
    goals = np.stack([c.goal_ticks for c in commands])
    return _replay(rig, times, goals, [(c.accel_ms, c.move_ms) for c in commands], physics, 0, tail_s, variant,
                   start_ticks)


def _replay(rig: Rig, times_s: np.ndarray, goals: np.ndarray, profiles: list, physics: bool, period_ms: int,
            tail_s: float, variant: int | None = None,
            start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    sim = simulated_bus(rig, physics, variant)
    start = goals[0] if start is None else np.asarray(start)
    servos = [sim.bus.servos[j.servo_id] for j in rig.joints]
    for k, servo in enumerate(servos):
        servo.write(DRIVE_MODE, bytes([TIME_BASED_PROFILE]))
        servo.write(PROFILE_VELOCITY, period_ms.to_bytes(4, "little"))
        servo.motor = servo.traj = servo.goal = float(start[k])
        if sim.twin is not None:
            sim.twin.place(servo.servo_id, servo.motor)
        servo.write(TORQUE_ENABLE, bytes([1]))
    steps = int(round((times_s[-1] + tail_s) * 1000))
    out_t, out = np.arange(1, steps + 1) / 1000.0, np.empty((steps, len(servos)))
    item = 0
    for n in range(steps):
        while item < len(times_s) and times_s[item] <= n / 1000.0 + 1e-9:
            for k, servo in enumerate(servos):
                if profiles[item] is not None:
                    accel_ms, move_ms = profiles[item]
                    servo.write(PROFILE_ACCELERATION, int(accel_ms[k]).to_bytes(4, "little"))
                    servo.write(PROFILE_VELOCITY, int(move_ms[k]).to_bytes(4, "little"))
                servo.write(GOAL_POSITION, int(goals[item, k]).to_bytes(4, "little", signed=True))
            item += 1
        sim.advance(out_t[n])
        out[n] = [s.motor for s in servos]
    angles = np.stack([j.from_ticks(out[:, k]) for k, j in enumerate(rig.joints)], axis=1)
    return out_t, angles


def tracking_figures(rig: Rig, trajectory: JointTrajectory, beats_s: np.ndarray, t: np.ndarray,
                     angles: np.ndarray) -> dict[str, float]:
    """Fidelity (mean and worst joint RMS, degrees) and beat arrival (robot/perform/analysis.py) of a replay."""
    names = [j.name for j in rig.joints]
    inside = t <= trajectory.times_s[-1]
    t, angles = t[inside], angles[inside]
    fidelity = fidelity_deg(trajectory, t, angles, names)
    planned = np.stack([np.interp(t, trajectory.times_s, trajectory.column(n)) for n in names], axis=1)
    arrival = beat_arrival(t, wrist_path(rig, planned, names), wrist_path(rig, angles, names),
                           beats_s[beats_s <= t[-1]])
    return {"fidelity_mean_deg": float(np.mean(list(fidelity.values()))), "fidelity_worst_deg": max(fidelity.values()),
            **{f"arrival_{k}": v for k, v in arrival.items()}}
