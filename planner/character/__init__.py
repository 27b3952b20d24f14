"""Character animation (paper §10): H-Anim LOA1 upper body, analytic arm IK, BVH export.

    anim = animate(plan, fps=60)      # joint rotations per frame
    text = to_bvh(anim)               # the BVH file's text
"""

from .animation import Animation, animate, world_positions
from .bvh import bvh_chunks, to_bvh
from .skeleton import loa1_skeleton

__all__ = ["Animation", "animate", "bvh_chunks", "loa1_skeleton", "to_bvh", "world_positions"]
