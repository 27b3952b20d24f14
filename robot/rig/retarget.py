"""MotionPlan → JointTrajectory for a rig: workspace scaling, arm IK, direct waist/head, feasibility.

1. Sample the plan at the rig's control rate.
2. Each wrist path is mapped into the rig's workspace by one uniform scale about the shoulder (the
   path keeps its shape): p_rig = shoulder_rig + k · (p − shoulder_character). k is the rig's
   `workspace_scale`, or by default the largest scale that puts the style's whole reach area within
   90 % of the arm's reach.
3. Closed-form arm IK (robot.rig.kinematics); the waist and head channels map directly (a rig without a
   `waist_roll` joint turns its `waist_yaw` joint for the plan's lean as well as its twist).
4. Beat accents: the plan stops dead on a beat; a servo cannot. The plan is sampled on a warped clock
   near each beat (robot.rig.feasibility.stop_warp) so the arm brakes at its acceleration limit along the
   same path and comes to rest exactly on the beat.
5. Position limits clip (hard); then robot.rig.feasibility makes speed and acceleration feasible by making
   the motion smaller where it must, never later. A rig without a channel's joints does not perform it.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import check_sample_count
from midi_dancer.planner.motion import MotionPlan
from midi_dancer.planner.style import Style

from .feasibility import Limits, make_feasible, stop_warp
from .kinematics import forward, inverse
from .rigs import ARM_ROLES, Arm, Joint, Rig
from .trajectory import JointTrajectory


class RetargetError(MidiDancerError):
    """A plan that cannot become joint angles for this rig."""


REACH_FRACTION = 0.9  # the style's reach area is scaled into this fraction of the arm's reach
MAX_BRAKING_FRACTION = 1.0  # a beat's braking takes at most this share of the curve into it
BRAKING_MARGIN = 1.25  # brake a little longer than the limit needs, so the exact pass never lags
LIMITED_DEG = 0.05  # a sample moved more than this by the limits counts as limited
VISIBLE_DEG = 3.0  # a joint this far (deg) off its plan is a visible change of the dance (robot/rig/verdict.py)
TORQUE_BUDGET = 0.8  # a joint may ask this share of its stall torque (the rest: the P control's error, the model's)


@dataclass(frozen=True)
class JointReport:
    name: str
    limited_samples: int
    largest_change_deg: float
    visible_samples: int  # samples more than VISIBLE_DEG off the plan
    demanded_speed_ratio: float  # the plan's peak speed over the joint's limit (before)
    speed_ratio: float  # after: at most 1
    acceleration_ratio: float  # after: at most 1 (up to the final position clamp)
    torque_ratio: float | None = None  # the peak torque it asks over the servo's stall torque (None: no MuJoCo)


@dataclass(frozen=True)
class RetargetReport:
    rig: str
    samples: int
    rate_hz: float
    workspace_scale: dict[str, float]
    unreachable_samples: dict[str, int]
    iterations: int
    joints: tuple[JointReport, ...] = field(default=())
    visible_samples: int = 0  # samples in which any joint is more than VISIBLE_DEG off its plan

    @property
    def limited_samples(self) -> int:
        return max((j.limited_samples for j in self.joints), default=0)

    @property
    def largest_change_deg(self) -> float:
        return max((j.largest_change_deg for j in self.joints), default=0.0)

    @property
    def worst_speed_ratio(self) -> float:
        return max((j.speed_ratio for j in self.joints), default=0.0)

    def as_dict(self) -> dict:
        return {
            "rig": self.rig, "samples": self.samples, "rate_hz": self.rate_hz,
            "workspace_scale": {k: round(v, 5) for k, v in self.workspace_scale.items()},
            "unreachable_samples": self.unreachable_samples, "iterations": self.iterations,
            "limited_samples": self.limited_samples, "visible_samples": self.visible_samples,
            "largest_change_deg": round(self.largest_change_deg, 3),
            "worst_speed_ratio": round(self.worst_speed_ratio, 4),
            "joints": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in j.__dict__.items()}
                       for j in self.joints],
        }


def workspace_scale(rig: Rig, arm: Arm, style: Style) -> float:
    """The uniform scale from the plan's wrist space to this arm's (rig setting, or automatic)."""
    if rig.workspace_scale > 0:
        return rig.workspace_scale
    shoulder = character_shoulder(rig, arm.side)
    side = 1.0 if arm.side == "left" else -1.0  # the left arm's reach area mirrors the right's
    corners = np.array([[side * -x, y, style.plane_z] for x, y in itertools.product(style.reach_x, style.reach_y)])
    farthest = float(np.max(np.linalg.norm(corners - shoulder, axis=1)))
    return REACH_FRACTION * arm.reach_mm / farthest


def accent_interval_s(rig: Rig, style: Style) -> float:
    """The shortest time between accents the rig's arms can show (s): an accent arrives, stops dead and
    leaves again, each a move of the accent's height (L1 for one beat, at the arm's workspace scale, as an
    angle of its whole reach) from rest to rest under the arm joints' acceleration limit — two moves of
    2·√(angle / acceleration) each. 0 for a rig without arms."""
    times = [0.0]
    for arm in rig.arms.values():
        height = style.l1 * workspace_scale(rig, arm, style)  # mm on the rig
        angle = height / max(arm.reach_mm, 1e-9)  # rad
        joints = [rig.joint(f"{arm.side}_{part}") for part in ARM_ROLES]
        acceleration = min(np.radians(j.max_acceleration_dps2) for j in joints if j is not None)
        times.append(2 * 2 * float(np.sqrt(angle / acceleration)))
    return max(times)


def style_for_rig(style: Style, rig: Rig) -> Style:
    """The style with its accents no closer than the rig can show them (`accent_interval_s`): on fast music
    the metrical level moves to every second beat or every bar (planner.motion.meter) rather than asking
    the servos for stops they cannot make."""
    if style.min_accent_s <= 0:  # the paper presets accent every beat
        return style
    return style.replace(min_accent_s=max(style.min_accent_s, accent_interval_s(rig, style)))


def character_shoulder(rig: Rig, side: str) -> np.ndarray:
    return np.array([rig.character_shoulder_mm * (1.0 if side == "left" else -1.0), 0.0, 0.0])


def rig_wrist_targets(rig: Rig, arm: Arm, wrist_mm: np.ndarray, scale: float) -> np.ndarray:
    """The plan's wrist positions mapped into the rig's workspace (mm, body frame)."""
    return np.asarray(arm.shoulder_mm) + scale * (wrist_mm - character_shoulder(rig, arm.side))


def retarget(plan: MotionPlan, rig: Rig,
             progress: Callable[[float], None] | None = None) -> tuple[JointTrajectory, RetargetReport]:
    """The rig's joint trajectory for a plan, feasible for every joint, and what it took (`progress` is
    told the fraction of the feasibility pass done: the long part of a long song)."""
    dt = 1.0 / rig.control_hz
    check_sample_count(plan.duration_s, rig.control_hz, f"{rig.source}: bus.control_hz", RetargetError)
    times = np.arange(0.0, plan.duration_s + dt / 2, dt)
    beats, braking = _braking_times(plan, rig)
    wanted, scales, unreachable = _joint_targets(plan, rig, stop_warp(times, beats, braking))
    joints = [j for j in rig.joints if j.role in wanted]
    q = np.empty((len(joints), len(times)))
    for n, joint in enumerate(joints):  # one channel at a time: `wanted` is let go as q fills
        q[n] = wanted.pop(joint.role)
    limits = joint_limits(joints)
    anchors = np.unique(np.clip(np.rint(beats / dt).astype(np.int64), 0, len(times) - 1))
    if not np.all(np.isfinite(q)):
        raise RetargetError(f"{rig.source}: the rig's kinematics give joint angles that are not numbers "
                            "(NaN or inf): check its arm lengths and shoulder positions")
    overloaded = _torque_check(rig, times) if joints == list(rig.joints) else None
    feasible, iterations = make_feasible(q, limits, dt, anchors, progress=progress, overloaded=overloaded)
    joint_reports, off_plan = [], np.zeros(len(times), bool)  # off_plan: any joint visibly off its plan
    for i, j in enumerate(joints):  # a row at a time (no whole copy of a long song's path)
        joint_report, visible = _joint_report(j.name, q[i], feasible[i], limits, i, dt)
        joint_reports.append(joint_report)
        off_plan |= visible
    reports = tuple(joint_reports)
    if joints == list(rig.joints):
        reports = _with_torque(reports, rig, times, feasible.T)
    trajectory = JointTrajectory(times, tuple(j.name for j in joints), feasible.T, rig.control_hz)
    report = RetargetReport(rig.name, len(times), rig.control_hz, scales, unreachable, iterations, reports,
                            int(np.count_nonzero(off_plan)))
    return trajectory, report


def _torque_check(rig: Rig, times: np.ndarray):
    """Where a joint asks more than TORQUE_BUDGET of its stall torque (the rig's physics), for the
    feasibility pass; None without MuJoCo (the report then says nothing of torque)."""
    from .rig_model import PhysicsError, overload_check

    try:
        return overload_check(rig, times, TORQUE_BUDGET)
    except PhysicsError:
        return None


def _with_torque(reports: tuple[JointReport, ...], rig: Rig, times: np.ndarray,
                 angles: np.ndarray) -> tuple[JointReport, ...]:
    """The reports with each joint's peak torque demand over its stall torque (robot/rig/rig_model.py; the rig's
    `[physics]` masses), when MuJoCo is installed."""
    from ..dynamixel.motor import DRIVES
    from .rig_model import PhysicsError, torque_demand_nm

    try:
        demand = torque_demand_nm(rig, times, angles)
    except PhysicsError:
        return reports
    return tuple(dataclasses.replace(r, torque_ratio=float(demand[i]) / DRIVES[j.model.name].stall_torque_nm)
                 for i, (r, j) in enumerate(zip(reports, rig.joints, strict=True)))


def joint_limits(joints: list[Joint]) -> Limits:
    """The calibrated position, speed and acceleration limits of joints, in radians."""
    return Limits(
        low=np.array([j.limits_rad[0] for j in joints]), high=np.array([j.limits_rad[1] for j in joints]),
        speed=np.radians([j.max_velocity_dps for j in joints]),
        acceleration=np.radians([j.max_acceleration_dps2 for j in joints]),
    )


def plan_angles(plan: MotionPlan, rig: Rig, times: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Joint angles (rad) by role for the plan at `times` (s), braking into each beat stop, and the
    times of those beat stops."""
    beats, braking = _braking_times(plan, rig, (float(times[0]), float(times[-1])))
    wanted, _, _ = _joint_targets(plan, rig, stop_warp(times, beats, braking))
    return wanted, beats


def _joint_targets(plan: MotionPlan, rig: Rig, plan_times: np.ndarray) -> tuple[dict[str, np.ndarray], dict, dict]:
    """Joint angles (rad) by role for the plan sampled at `plan_times`; workspace scales; unreachable counts."""
    frames = plan.sample(plan_times)
    wanted: dict[str, np.ndarray] = {}
    scales, unreachable = {}, {}
    for side, arm in rig.arms.items():
        scale = workspace_scale(rig, arm, plan.style)
        wrist = frames.right if side == "right" else frames.left
        ik = inverse(arm, rig_wrist_targets(rig, arm, wrist, scale))
        for k, part in enumerate(ARM_ROLES):
            wanted[f"{side}_{part}"] = ik.angles[:, k]
        scales[side], unreachable[side] = scale, int(ik.unreachable.sum())
    if rig.joint("waist_roll") is not None:
        wanted["waist_roll"] = np.radians(frames.waist_lean)
        wanted["waist_yaw"] = np.radians(frames.waist_yaw)
    else:  # a rig with only a yaw servo twists where the plan leans
        wanted["waist_yaw"] = np.radians(frames.waist_yaw + frames.waist_lean)
    wanted["head_pitch"] = np.radians(frames.head_pitch)
    return wanted, scales, unreachable


def _braking_times(plan: MotionPlan, rig: Rig, between: tuple[float, float] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """For each beat key (only those within `between` (s) when given): the braking time τ = 4·v/a·margin
    for the arm joint that needs longest (v its speed arriving at the beat), capped at
    `MAX_BRAKING_FRACTION` of the curve into the beat."""
    keys = plan.keys.times_s
    index = np.flatnonzero(plan.keys.is_beat)
    index = index[index > 0]
    if between is not None:
        index = index[(keys[index] >= between[0]) & (keys[index] <= between[1] + (keys[index] - keys[index - 1]))]
    if len(index) == 0 or not rig.arms:
        return keys[index], np.zeros(len(index))
    beats = keys[index]
    h = 1e-3
    wanted, _, _ = _joint_targets(plan, rig, np.concatenate([beats - h, beats]))
    need = np.zeros(len(beats))
    for j in rig.joints:
        if j.role in wanted and not j.role.startswith(("waist", "head")):
            before, at = wanted[j.role][: len(beats)], wanted[j.role][len(beats):]
            need = np.maximum(need, np.abs(at - before) / h / np.radians(j.max_acceleration_dps2))
    braking = np.minimum(4.0 * BRAKING_MARGIN * need, MAX_BRAKING_FRACTION * (keys[index] - keys[index - 1]))
    return beats, braking


def _joint_report(name: str, wanted: np.ndarray, got: np.ndarray, limits: Limits, i: int,
                  dt: float) -> tuple[JointReport, np.ndarray]:
    """A joint's report, and where (bool per sample) it is more than VISIBLE_DEG off its plan."""
    change = np.degrees(np.abs(got - wanted))
    demanded = np.abs(np.diff(wanted)) / dt if len(wanted) > 1 else np.zeros(1)
    speed = np.abs(np.diff(got)) / dt if len(got) > 1 else np.zeros(1)
    acc = np.abs(np.diff(got, 2)) / dt**2 if len(got) > 2 else np.zeros(1)
    visible = change > VISIBLE_DEG
    return JointReport(
        name=name,
        limited_samples=int(np.sum(change > LIMITED_DEG)),
        largest_change_deg=float(change.max(initial=0.0)),
        visible_samples=int(np.count_nonzero(visible)),
        demanded_speed_ratio=float(demanded.max(initial=0.0) / limits.speed[i]),
        speed_ratio=float(speed.max(initial=0.0) / limits.speed[i]),
        acceleration_ratio=float(acc.max(initial=0.0) / limits.acceleration[i]),
    ), visible


def rig_wrist_path(rig: Rig, trajectory: JointTrajectory, side: str) -> np.ndarray:
    """Forward kinematics of a trajectory: the rig's wrist positions (k, 3) mm for one arm."""
    arm = rig.arms[side]
    names = [next(j.name for j in rig.joints if j.role == f"{side}_{part}") for part in ARM_ROLES]
    return forward(arm, np.stack([trajectory.column(n) for n in names], axis=1))
