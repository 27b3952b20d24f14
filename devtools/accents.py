"""Where a rig's wrist really stops on the beat accents, against the plan: an analysis the tests use to
check that retargeting keeps the accents on time (not part of the package)."""

from __future__ import annotations

import numpy as np
from midi_dancer.planner.motion import MotionPlan
from midi_dancer.robot.rig import Rig
from midi_dancer.robot.rig.retarget import rig_wrist_path, rig_wrist_targets, workspace_scale
from midi_dancer.robot.rig.trajectory import JointTrajectory

STOPPED = 0.25  # an accent has stopped when the wrist is below this fraction of its approach's peak speed
APPROACH_S = 0.25  # the approach to a beat: this long before it


def _stop_times(path: np.ndarray, times: np.ndarray, beats: np.ndarray) -> dict[float, float]:
    """For each beat: the start of the first control period after the approach's peak speed (within
    APPROACH_S before the beat) in which the wrist moves slower than STOPPED × that peak."""
    dt = times[1] - times[0]
    speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / dt
    out = {}
    for beat in beats:
        before = np.flatnonzero((times[:-1] >= beat - APPROACH_S) & (times[:-1] < beat - 1e-9))
        if len(before) < 3 or beat > times[-1] - APPROACH_S:
            continue
        peak = before[np.argmax(speed[before])]
        if speed[peak] < 5.0:  # mm/s: no real approach to this beat
            continue
        later = np.flatnonzero(speed[peak:] < STOPPED * speed[peak])
        if len(later):
            out[float(beat)] = float(times[peak + later[0]])
    return out


def accent_offsets(plan: MotionPlan, rig: Rig, trajectory: JointTrajectory) -> np.ndarray:
    """Seconds by which the rig's right wrist ends each beat accent's stop later (+) or earlier (−) than
    the plan does, for the accents the plan stops sharply on (within one period of the beat)."""
    if "right" not in rig.arms or len(trajectory.times_s) < 2:
        return np.zeros(0)
    arm = rig.arms["right"]
    times = trajectory.times_s
    planned = rig_wrist_targets(rig, arm, plan.sample(times).right, workspace_scale(rig, arm, plan.style))
    want = _stop_times(planned, times, plan.beat_times)
    got = _stop_times(rig_wrist_path(rig, trajectory, "right"), times, plan.beat_times)
    dt = 1.0 / rig.control_hz
    accents = sorted(b for b in set(want) & set(got) if abs(want[b] - b) <= dt + 1e-9)
    return np.array([got[b] - want[b] for b in accents])
