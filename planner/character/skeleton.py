"""The H-Anim LOA1 humanoid (H-Anim 1.1 joint names): hierarchy and default segment lengths (mm).

LOA1: HumanoidRoot → sacroiliac → hips, knees, ankles (the legs stay still); HumanoidRoot → vl5 (lower
spine: the waist sway) → skullbase (the head nod), l_/r_shoulder → elbow → wrist. In the rest pose
the arms hang straight down. Frame: x to the character's left, y up, z forward; HumanoidRoot at the
pelvis. The planner's body frame (origin between the shoulders) is `SHOULDER_CENTRE` in vl5's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SkeletonJoint:
    name: str
    parent: str | None
    offset_mm: tuple[float, float, float]  # from the parent joint, rest pose
    end_site_mm: tuple[float, float, float] | None = None  # for leaf joints (BVH End Site)


def loa1_skeleton(scale: float = 1.0, shoulder_half_width_mm: float = 180.0, upper_arm_mm: float = 300.0,
                  forearm_mm: float = 260.0) -> tuple[SkeletonJoint, ...]:
    """The LOA1 joints, parents before children. `scale` multiplies every length."""
    s = scale
    w = shoulder_half_width_mm * s

    def j(name, parent, x, y, z, end=None):
        return SkeletonJoint(name, parent, (x * s, y * s, z * s), None if end is None else tuple(v * s for v in end))

    return (
        j("HumanoidRoot", None, 0, 1000, 0),
        j("sacroiliac", "HumanoidRoot", 0, -50, 0),
        j("l_hip", "sacroiliac", 100, -50, 0),
        j("l_knee", "l_hip", 0, -430, 0),
        j("l_ankle", "l_knee", 0, -420, 0, end=(0, -60, 120)),
        j("r_hip", "sacroiliac", -100, -50, 0),
        j("r_knee", "r_hip", 0, -430, 0),
        j("r_ankle", "r_knee", 0, -420, 0, end=(0, -60, 120)),
        j("vl5", "HumanoidRoot", 0, 100, 0),
        j("skullbase", "vl5", 0, 480, 0, end=(0, 220, 0)),
        SkeletonJoint("l_shoulder", "vl5", (w, 400 * s, 0.0)),
        j("l_elbow", "l_shoulder", 0, -upper_arm_mm, 0),
        j("l_wrist", "l_elbow", 0, -forearm_mm, 0, end=(0, -80, 0)),
        SkeletonJoint("r_shoulder", "vl5", (-w, 400 * s, 0.0)),
        j("r_elbow", "r_shoulder", 0, -upper_arm_mm, 0),
        j("r_wrist", "r_elbow", 0, -forearm_mm, 0, end=(0, -80, 0)),
    )


def shoulder_centre(joints: tuple[SkeletonJoint, ...]) -> np.ndarray:
    """The planner's body-frame origin (between the shoulders) in vl5's frame, mm."""
    by = {j.name: j for j in joints}
    return (np.array(by["l_shoulder"].offset_mm) + np.array(by["r_shoulder"].offset_mm)) / 2
