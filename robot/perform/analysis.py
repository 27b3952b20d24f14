"""What the audience sees, from the simulator's 1 kHz truth: fidelity to the plan and beat timing; and,
on any bus, the planned and the true motion a report keeps for its picture (`motion_record`)."""

from __future__ import annotations

import numpy as np

from ..rig import ARM_ROLES, Rig
from ..rig.kinematics import forward
from ..rig.trajectory import JointTrajectory

SPEED_WINDOW_S = 0.25  # kinematic beats are looked for within this of each music beat


def true_angles(rig: Rig, recording: dict, start_sim_s: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(performance times s, joint angles (k, J) rad, joint names) of the recorded true shaft positions."""
    ids = list(recording["ids"])
    t = recording["t_s"] - start_sim_s
    names, columns = [], []
    for joint in rig.joints:
        names.append(joint.name)
        columns.append(joint.from_ticks(recording["position_ticks"][:, ids.index(joint.servo_id)]))
    return t, np.stack(columns, axis=1), names


def fidelity_deg(trajectory: JointTrajectory, t: np.ndarray, angles: np.ndarray, names: list[str],
                 until_s: float | None = None) -> dict[str, float]:
    """RMS of true angle − planned angle per joint (degrees), over the song (or its first `until_s` s)."""
    end = trajectory.times_s[-1] if until_s is None else until_s
    inside = (t >= trajectory.times_s[0]) & (t <= end)
    out = {}
    for i, name in enumerate(names):
        planned = np.interp(t[inside], trajectory.times_s, trajectory.column(name))
        out[name] = float(np.degrees(np.sqrt(np.mean((angles[inside, i] - planned) ** 2))))
    return out


def wrist_path(rig: Rig, angles: np.ndarray, names: list[str], side: str = "right") -> np.ndarray:
    """The wrist's positions (k, 3) in mm (body frame) of joint angles (k, J) in rig joint order."""
    arm = rig.arms[side]
    cols = [names.index(next(j.name for j in rig.joints if j.role == f"{side}_{p}")) for p in ARM_ROLES]
    return forward(arm, angles[:, cols])


def wrist_speed(rig: Rig, t: np.ndarray, angles: np.ndarray, names: list[str], side: str = "right") -> np.ndarray:
    path = wrist_path(rig, angles, names, side)
    return np.r_[np.linalg.norm(np.diff(path, axis=0), axis=1) / np.diff(t), 0.0]


def kinematic_beats(t: np.ndarray, speed: np.ndarray, min_gap_s: float = 0.1) -> np.ndarray:
    """Times of local minima of a speed signal after a real approach (≥ 30 % below the preceding peak)."""
    smooth = np.convolve(speed, np.ones(5) / 5, mode="same")
    minima = np.flatnonzero((smooth[1:-1] < smooth[:-2]) & (smooth[1:-1] <= smooth[2:])) + 1
    out: list[float] = []
    for k in minima:
        before = smooth[max(0, k - int(0.25 / max(t[1] - t[0], 1e-6))) : k]
        if len(before) and smooth[k] < 0.7 * before.max() and (not out or t[k] - out[-1] >= min_gap_s):
            out.append(float(t[k]))
    return np.array(out)


def beat_alignment(music_beats: np.ndarray, motion_beats: np.ndarray, sigma_s: float = 0.05) -> dict[str, float]:
    """Beat Alignment Score both ways (σ = 50 ms) and the timing error of the nearest motion beat."""
    if len(music_beats) == 0 or len(motion_beats) == 0:
        return {"bas_music": 0.0, "bas_motion": 0.0, "error_median_ms": float("nan"), "error_p95_ms": float("nan")}
    d = np.abs(music_beats[:, None] - motion_beats[None, :])
    nearest_motion = d.min(axis=1)  # per music beat (Bailando form)
    nearest_music = d.min(axis=0)  # per motion beat (AI Choreographer / FACT form)
    return {
        "bas_music": float(np.mean(np.exp(-(nearest_motion**2) / (2 * sigma_s**2)))),
        "bas_motion": float(np.mean(np.exp(-(nearest_music**2) / (2 * sigma_s**2)))),
        "error_median_ms": float(np.median(nearest_motion) * 1000),
        "error_p95_ms": float(np.percentile(nearest_motion, 95) * 1000),
    }


ARRIVED_MM = 3.0  # the wrist has arrived at a beat's pose when it is this close to it
ARRIVAL_WINDOW_S = (0.15, 0.15)  # looked for from this long before the beat to this long after it


def beat_arrival(t: np.ndarray, planned_mm: np.ndarray, true_mm: np.ndarray, beats_s: np.ndarray) -> dict[str, float]:
    """When the servos bring the wrist to each beat's pose, against when the plan does: for each beat, the
    planned wrist's pose at the beat; the first time within `ARRIVAL_WINDOW_S` each path comes within
    `ARRIVED_MM` of it; true minus planned (a path that never arrives counts as the window's end). Only
    beats the plan itself arrives at count: a plan off its beat is not the servos' fault. Paths (k, 3) mm
    sampled at `t` s."""
    offsets, arrived = [], 0
    for beat in beats_s:
        inside = (t >= beat - ARRIVAL_WINDOW_S[0]) & (t <= beat + ARRIVAL_WINDOW_S[1])
        if not inside.any():
            continue
        window_t = t[inside]
        target = planned_mm[min(int(np.searchsorted(t, beat)), len(t) - 1)]
        planned_near = np.linalg.norm(planned_mm[inside] - target, axis=1) <= ARRIVED_MM
        if not planned_near.any():
            continue
        true_near = np.linalg.norm(true_mm[inside] - target, axis=1) <= ARRIVED_MM
        arrived += bool(true_near.any())
        true_at = window_t[true_near.argmax()] if true_near.any() else window_t[-1]
        offsets.append(true_at - window_t[planned_near.argmax()])
    if not offsets:
        return {"beats": 0}
    late = np.array(offsets) * 1000
    return {"beats": len(late), "arrived": arrived / len(late), "late_median_ms": float(np.median(late)),
            "error_median_ms": float(np.median(np.abs(late))), "error_p95_ms": float(np.percentile(np.abs(late), 95))}


def analyse_recording(rig: Rig, trajectory: JointTrajectory, beat_times_s: np.ndarray, recording: dict, report,
                      sim_started_at: float) -> dict:
    """Fidelity, bus load and beat alignment of a performance, from the simulator's recording
    (`Recorder.arrays()`; `sim_started_at`: the monotonic clock at simulated time 0)."""
    t, angles, names = true_angles(rig, recording, report.performance_start - sim_started_at)
    seconds = max(report.duration_s + report.start_ramp_s, 1e-9)
    performed_s = min(float(trajectory.times_s[-1]), report.duration_s)  # a stopped show: the part performed
    out: dict = {"bus_load": round(report.bytes_written * 10 / rig.baud / seconds, 4)}
    if performed_s <= 0:  # stopped before the show began: nothing to compare
        return out
    fidelity = fidelity_deg(trajectory, t, angles, names, performed_s)
    out["fidelity_rms_deg"] = {k: round(v, 3) for k, v in fidelity.items()}
    if "right" in rig.arms:
        inside = (t >= 0) & (t <= performed_s)
        motion = kinematic_beats(t[inside], wrist_speed(rig, t[inside], angles[inside], names))
        beats = beat_times_s[beat_times_s <= performed_s]
        out["beats"] = {k: round(v, 4) for k, v in beat_alignment(beats, motion).items()}
        planned_t = t[inside]
        planned = np.stack([np.interp(planned_t, trajectory.times_s, trajectory.column(n)) for n in names], axis=1)
        true_path = wrist_path(rig, angles[inside], names)
        arrival = beat_arrival(planned_t, wrist_path(rig, planned, names), true_path, beats)
        out["arrival"] = {k: round(v, 4) for k, v in arrival.items()}
    return out


def motion_record(rig: Rig, trajectory: JointTrajectory | None, report, beats_s: np.ndarray,
                  accents_s: np.ndarray | None = None) -> dict:
    """What `midi-dancer report` draws, from what the performance read on the bus (real or simulated): the
    true angle of each joint at every telemetry read (degrees; 10 Hz); the planned angle at the same times
    (from `trajectory`; without one — a live show, planned as it goes — the goal last written before each
    read, "commanded"); each joint's limits; the song's beats and the dance's accents (s) — JSON-ready."""
    t = np.asarray(report.telemetry_t_s, dtype=np.float64)
    ticks = np.asarray(report.telemetry_ticks, dtype=np.float64).reshape(len(t), len(rig.joints))
    goals = np.asarray(report.telemetry_goal_ticks, dtype=np.float64).reshape(-1, len(rig.joints))
    joints = []
    for k, joint in enumerate(rig.joints):
        if trajectory is not None:
            planned = np.interp(t, trajectory.times_s, trajectory.column(joint.name)) if len(t) else t
        else:
            planned = joint.from_ticks(goals[:, k]) if len(goals) == len(t) else np.full(len(t), np.nan)
        joints.append({"name": joint.name, "limits_deg": [joint.min_deg, joint.max_deg],
                       "true_deg": np.round(np.degrees(joint.from_ticks(ticks[:, k])), 2).tolist(),
                       "planned_deg": [None if not np.isfinite(v) else v
                                       for v in np.round(np.degrees(planned), 2).tolist()]})
    end = float(trajectory.times_s[-1]) if trajectory is not None else float(t[-1]) if len(t) else 0.0
    accents = np.asarray(accents_s if accents_s is not None else [], dtype=np.float64)
    return {"t_s": np.round(t, 3).tolist(), "joints": joints,
            "planned": "commanded" if trajectory is None else "planned",
            "beats_s": np.round(beats_s[beats_s <= end], 3).tolist(),
            "accents_s": np.round(accents[accents <= end], 3).tolist()}
