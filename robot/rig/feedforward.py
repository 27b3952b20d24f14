"""What each goal must be for the shaft to be where the plan wants it: the servos' tracking compensated.

A position servo drives its motor with PWM = KPP × (goal − shaft) (robot/dynamixel/motor.py): to follow a moving
plan it must trail it — by what the motor's back-EMF, the links' inertia and gravity and the gears'
friction ask of it. Two ways to send goals that make up for it (`Rig.compensation`):

- `lag` (model-free): each joint's goals are taken its measured `tracking_lag_ms` ahead along its own
  trajectory (`calibrate --latency` measures it: robot/bus/latency.py), plus, in dense streaming, the one
  control period of the per-frame profile, and moved by its measured `friction_offset_deg` the way it
  moves (the error its P control needs against the gears' friction, at any speed). Gravity's static
  error stays (it depends on the pose: `model` knows it).
- `model`: the torque each joint needs to follow the plan — inverse dynamics of the rig's links from its
  `[physics]` table (MuJoCo: inertia, coupling, gravity), the rotor's inertia, the back-EMF and the gears'
  friction (robot/dynamixel/motor.py, from the datasheet) — turned into the PWM that gives it and so into the
  position error the servo's P gain (its model's default) turns into that PWM; that error is added to
  the plan. Goals go one control period ahead as well (dense streaming's per-frame profile delays the
  servo's own trajectory by one period). Exact for a rig whose masses are right; an offset is never
  more than `MAX_OFFSET_DEG`, and every goal stays inside the joint's calibrated limits.
Angles in radians, times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamixel.control_table import TABLES
from ..dynamixel.models import degrees_to_ticks, ticks_to_radians
from .rigs import Rig

MAX_OFFSET_DEG = 15.0
FRICTION_SPEED_RAD_S = 0.05  # the friction's sign is smoothed over this speed (no jump at a reversal)
FRICTION_FADE_DPS = 2.0  # `lag`: the friction offset fades in over this speed (deg/s): none at rest


@dataclass(frozen=True)
class Compensation:
    """How a show's goals make up for the servos' tracking, for perform and live alike: `kind` "none",
    "lag" or "model" (`model` only where MuJoCo is installed: else `lag`); `name` as a report says it;
    `leads_s` how far ahead (s of the trajectory) each joint's goals are taken; `friction_deg` each joint's
    friction offset (`lag` only)."""

    kind: str
    name: str
    leads_s: np.ndarray
    friction_deg: np.ndarray

    def friction_offsets_deg(self, speed_dps: np.ndarray) -> np.ndarray:
        """Each joint's friction offset (deg, in its own sense) the way it moves at `speed_dps`, fading in
        over the slowest FRICTION_FADE_DPS: at rest nothing is added."""
        return self.friction_deg * np.clip(np.asarray(speed_dps) / FRICTION_FADE_DPS, -1.0, 1.0)


def compensation_for(rig: Rig, compensate: bool = True, profiled: bool = False) -> Compensation:
    """The rig's `compensation` (or none, when `compensate` is off) for dense or `profiled` goals. Dense
    goals each carry a profile one control period long (DynamixelBus.configure): the servo's own
    trajectory reaches a goal one period after it is written, so every goal goes that much ahead too."""
    joints = len(rig.joints)
    kind = rig.compensation if compensate else "none"
    if kind == "model" and not model_available():
        kind = "lag"  # no MuJoCo: the measured lags still help
    profile_s = 0.0 if profiled else 1.0 / rig.control_hz
    if kind == "none":
        return Compensation("none", "none", np.zeros(joints), np.zeros(joints))
    if kind == "model":
        return Compensation("model", "model", np.full(joints, profile_s), np.zeros(joints))
    leads = np.array([j.tracking_lag_ms / 1000.0 + profile_s for j in rig.joints])
    return Compensation("lag", lag_name(rig), leads, np.array([j.friction_offset_deg for j in rig.joints]))


def compensated_frames(rig: Rig, trajectory, profiled: bool,
                       compensate: bool = True) -> tuple[np.ndarray, Compensation]:
    """The frames (ticks, k × J) a performance sends for `trajectory`, and how they were compensated."""
    frames = trajectory.to_ticks(rig)
    how = compensation_for(rig, compensate, profiled)
    if how.kind == "model":
        angles = np.stack([trajectory.column(j.name) for j in rig.joints], axis=1)
        return model_frames(rig, trajectory.times_s, angles, float(how.leads_s[0])), how
    if how.kind == "lag":
        led = lag_frames(trajectory.times_s, frames, list(how.leads_s))
        return friction_frames(rig, trajectory, led, how), how
    return frames, how


def lag_name(rig: Rig) -> str:
    """What `lag` compensation amounts to for this rig, as a report says it: "lag and friction", "lag", or
    "latency and profile only" (nothing measured by `calibrate --latency` yet)."""
    if any(j.friction_offset_deg for j in rig.joints):
        return "lag and friction"
    return "lag" if any(j.tracking_lag_ms for j in rig.joints) else "latency and profile only"


def compensation_advice(rig: Rig, compensate: bool = True, ideal_servos: bool = False) -> str | None:
    """One line when the show's compensation is not the one that lands the beat, and why (None when it
    is, or when compensation is off): nothing measured on this robot yet (not said for the simulator's
    `ideal_servos`, which trail by little), or `model` without MuJoCo."""
    if not compensate:
        return None
    if rig.compensation == "model" and not model_available():
        return f"compensation: `model` needs MuJoCo (pip install mujoco): using {lag_name(rig)} instead"
    if rig.compensation == "lag" and lag_name(rig) == "latency and profile only" and not ideal_servos:
        return ("compensation: nothing measured on this robot yet, so the servos trail the plan and come late "
                "to the beat: `midi-dancer calibrate --latency --rig my-rig.toml` measures it (on a copy of a "
                "default rig)")
    return None


def model_available() -> bool:
    """Whether `model` compensation can be had here (MuJoCo installed); else it falls back to `lag`."""
    from .rig_model import PhysicsError, require_physics

    try:
        require_physics()
    except PhysicsError:
        return False
    return True


def friction_frames(rig: Rig, trajectory, frames: np.ndarray, how: Compensation) -> np.ndarray:
    """Each joint's frames (ticks; its trajectory `how.leads_s` ahead) moved by its friction offset the
    way it moves there (`Compensation.friction_offsets_deg`), inside its calibrated limits: the error its
    P control needs against friction, given ahead. Unchanged where no joint has one."""
    if not how.friction_deg.any():
        return frames
    t = trajectory.times_s
    speed_dps = np.degrees(np.gradient(np.stack([trajectory.column(j.name) for j in rig.joints], axis=1), t, axis=0))
    ahead_dps = np.stack([np.interp(t + lead, t, speed_dps[:, k]) for k, lead in enumerate(how.leads_s)], axis=1)
    direction = np.array([j.direction for j in rig.joints])
    low, high = np.array([j.tick_limits() for j in rig.joints]).T
    moved = frames + direction * degrees_to_ticks(how.friction_offsets_deg(ahead_dps))
    return np.clip(np.rint(moved), low, high).astype(frames.dtype)


def lag_frames(times_s: np.ndarray, frames: np.ndarray, leads_s: list[float]) -> np.ndarray:
    """Each joint's frames (ticks) taken `leads_s` ahead along its own trajectory, holding the last pose at
    the end: every frame is still a pose of the trajectory, so nothing leaves the calibrated limits."""
    if not any(leads_s):
        return frames
    out = frames.copy()
    for k, lead in enumerate(leads_s):
        if lead > 0:
            out[:, k] = np.rint(np.interp(times_s + lead, times_s, frames[:, k].astype(np.float64)))
    return out


def model_offsets_rad(rig: Rig, times_s: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """The position error (k, J) radians, in each joint's sense, at which each servo's P control gives the
    torque the trajectory `angles_rad` (k, J, rig joint order) needs at `times_s`."""
    from ..dynamixel.motor import CONTROL_PERIOD_S, DRIVES, PWM_FULL, Motor
    from .rig_model import inverse_dynamics

    t = np.asarray(times_s, dtype=np.float64)
    q = np.asarray(angles_rad, dtype=np.float64)
    if len(t) < 2:
        return np.zeros_like(q)
    torque, velocity = inverse_dynamics(rig, t, q)  # the friction is added below, its sign smoothed
    pwm = np.empty_like(q)
    gains = np.empty((2, len(rig.joints)))  # P and D per joint, the table's units over 128 and 16
    for i, joint in enumerate(rig.joints):
        motor = Motor(DRIVES[joint.model.name], rig.load.friction)
        table = TABLES[joint.model.name]
        volts = table.nominal_voltage_01v / 10.0
        needed = (torque[:, i] + motor.back_emf_nm_s * velocity[:, i]
                  + motor.friction_nm * _friction_sign(velocity[:, i]))
        pwm[:, i] = needed / (motor.peak_torque_nm * volts / motor.drive.rated_v) * PWM_FULL
        gains[:, i] = table.item("position_p_gain").default / 128.0, table.item("position_d_gain").default / 16.0
    error_ticks = _error_for_pwm(pwm, gains[0], gains[1] * CONTROL_PERIOD_S / np.median(np.diff(t)))
    out = ticks_to_radians(error_ticks)
    return np.clip(out, -math.radians(MAX_OFFSET_DEG), math.radians(MAX_OFFSET_DEG))


def _error_for_pwm(pwm: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """The position errors e (ticks) at which PWM = kp·e + kd·(e − e_before) (the firmware's P and D, kd
    per sample step) gives `pwm` (k, J): e = (PWM + kd·e_before) / (kp + kd), a stable recursion."""
    out = np.empty_like(pwm)
    before = pwm[0] / kp
    for k in range(len(pwm)):
        before = out[k] = (pwm[k] + kd * before) / (kp + kd)
    return out


def _friction_sign(velocity: np.ndarray) -> np.ndarray:
    """The direction the gears' friction opposes: the motion's, smoothed over `FRICTION_SPEED_RAD_S`, and
    through a stop the direction the joint came from (static friction stops a P-controlled shaft short of
    its goal on that side; pushing on toward it brings it there)."""
    moving = np.abs(velocity) >= FRICTION_SPEED_RAD_S
    last = np.where(moving, np.sign(velocity), 0.0)
    index = np.where(moving, np.arange(len(velocity)), 0)
    np.maximum.accumulate(index, out=index)
    held = last[index]
    return np.where(moving, np.tanh(velocity / FRICTION_SPEED_RAD_S), held * np.tanh(1.0))


def model_frames(rig: Rig, times_s: np.ndarray, angles_rad: np.ndarray, lead_s: float) -> np.ndarray:
    """Frames (ticks, k × J) for `model` compensation: the plan `lead_s` ahead plus the model's offsets,
    inside each joint's calibrated limits."""
    t = np.asarray(times_s, dtype=np.float64)
    ahead = np.stack([np.interp(t + lead_s, t, angles_rad[:, i]) for i in range(angles_rad.shape[1])], axis=1)
    wanted = ahead + model_offsets_rad(rig, t, ahead)
    frames = np.empty(ahead.shape, dtype=np.int64)
    for i, joint in enumerate(rig.joints):
        low, high = joint.limits_rad
        frames[:, i] = joint.to_ticks(np.clip(wanted[:, i], low, high))
    return frames
