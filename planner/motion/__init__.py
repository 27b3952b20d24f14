"""Motion planning (paper §5): Melody + Segmentation + Style → MotionPlan.

    plan = plan_motion(melody, style)          # segments with the style's objective and limits
    frames = plan.sample(np.arange(0, plan.duration_s, 0.01))
    frames.right, frames.left        # (k, 3) wrist positions, mm, body frame
    frames.waist_yaw, frames.head_pitch   # (k,) degrees
"""

from __future__ import annotations

from .plan import MotionFrames, MotionPlan, plan_motion, plan_song, segment_with_style

__all__ = ["MotionFrames", "MotionPlan", "plan_motion", "plan_song", "segment_with_style"]
