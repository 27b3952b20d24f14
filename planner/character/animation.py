"""The character's joint rotations at a frame rate, from a MotionPlan (paper §10).

Per frame: vl5 leans about z by the waist lean and turns about the vertical by the waist yaw (lean
applied after the twist: R = Rz(lean) · Ry(yaw)), skullbase about x by the head pitch; each
arm's shoulder and elbow come from the analytic IK of the planned wrist position (in the torso's
frame: the plan's body frame moves with vl5); wrists, hips, knees and ankles stay at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from midi_dancer.errors import MidiDancerError

from ..inputs import check_sample_count
from ..motion import MotionPlan
from .ik import elbow_rotation, solve_arm
from .skeleton import SkeletonJoint, loa1_skeleton, shoulder_centre

DEFAULT_FPS = 60.0


def rotation_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], axis=1)


def rotation_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], axis=1)


def rotation_x(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], axis=1)


@dataclass(frozen=True)
class Animation:
    """Local rotations (frames, 3, 3) per joint name, at `fps`, plus what the IK had to do."""

    skeleton: tuple[SkeletonJoint, ...]
    fps: float
    times_s: np.ndarray
    rotations: dict[str, np.ndarray]
    planned_wrists: dict[str, np.ndarray]  # side → (frames, 3) mm in vl5's frame
    out_of_reach: dict[str, int]

    @property
    def frames(self) -> int:
        return len(self.times_s)


def frame_times(plan: MotionPlan, fps: float) -> np.ndarray:
    """The times (s) of every frame of the plan at `fps` (at most MAX_SAMPLES frames: MidiDancerError)."""
    check_sample_count(plan.duration_s, fps, "--fps", MidiDancerError)
    times = np.arange(0.0, plan.duration_s, 1.0 / fps)
    return times if len(times) else np.array([0.0])


def animate(plan: MotionPlan, fps: float = DEFAULT_FPS, scale: float = 1.0, times: np.ndarray | None = None
            ) -> Animation:
    """Joint rotations of the LOA1 humanoid performing the plan, `fps` frames per second: every frame,
    or those at `times` (s)."""
    skeleton = loa1_skeleton(scale)
    by = {j.name: j for j in skeleton}
    times = frame_times(plan, fps) if times is None else times
    frames = plan.sample(times)
    k = len(times)
    identity = np.broadcast_to(np.eye(3), (k, 3, 3))  # one read-only view for every joint at rest
    rotations = {j.name: identity for j in skeleton}
    rotations["vl5"] = np.einsum("kij,kjl->kil", rotation_z(np.radians(frames.waist_lean)),
                                 rotation_y(np.radians(frames.waist_yaw)))
    rotations["skullbase"] = rotation_x(np.radians(frames.head_pitch))
    centre = shoulder_centre(skeleton)
    planned, out = {}, {}
    for side, prefix, wrist in (("right", "r", frames.right), ("left", "l", frames.left)):
        shoulder = np.array(by[f"{prefix}_shoulder"].offset_mm)
        upper = -by[f"{prefix}_elbow"].offset_mm[1]
        fore = -by[f"{prefix}_wrist"].offset_mm[1]
        targets = (wrist * scale) + centre
        ik = solve_arm(shoulder, targets, upper, fore, -1.0 if side == "right" else 1.0)
        rotations[f"{prefix}_shoulder"] = ik.shoulder_rotation
        rotations[f"{prefix}_elbow"] = elbow_rotation(ik.elbow_flexion_rad)
        planned[side], out[side] = targets, int(ik.out_of_reach.sum())
    return Animation(skeleton, fps, times, rotations, planned, out)


def world_positions(animation: Animation, frame: int | None = None) -> dict[str, np.ndarray]:
    """Forward kinematics: every joint's position (frames, 3) mm in the world (or one frame's (3,))."""
    positions: dict[str, np.ndarray] = {}
    orient: dict[str, np.ndarray] = {}
    sel = slice(None) if frame is None else slice(frame, frame + 1)
    for joint in animation.skeleton:
        local = animation.rotations[joint.name][sel]
        offset = np.array(joint.offset_mm)
        if joint.parent is None:
            positions[joint.name] = np.broadcast_to(offset, (local.shape[0], 3)).copy()
            orient[joint.name] = local
        else:
            parent_r = orient[joint.parent]
            positions[joint.name] = positions[joint.parent] + np.einsum("kij,j->ki", parent_r, offset)
            orient[joint.name] = np.einsum("kij,kjl->kil", parent_r, local)
    if frame is not None:
        return {name: p[0] for name, p in positions.items()}
    return positions
