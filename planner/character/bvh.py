"""BVH export of an Animation: the full LOA1 hierarchy, ZXY Euler channels in degrees, centimetres (or
metres: `mm_per_unit` 1000).

Channel convention (as Blender, MotionBuilder and the CMU files read it): for `Zrotation Xrotation
Yrotation` a joint's local rotation is Rz · Rx · Ry; the root also has its position.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .animation import Animation
from .skeleton import SkeletonJoint

MM_PER_UNIT = 10.0  # BVH lengths in centimetres (the default)
UNITS = {"cm": 10.0, "m": 1000.0}  # millimetres per BVH unit


def euler_zxy_deg(rotations: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations → (k, 3) degrees (z, x, y) with R = Rz(z) · Rx(x) · Ry(y)."""
    x = np.arcsin(np.clip(rotations[:, 2, 1], -1.0, 1.0))
    z = np.arctan2(-rotations[:, 0, 1], rotations[:, 1, 1])
    y = np.arctan2(-rotations[:, 2, 0], rotations[:, 2, 2])
    return np.degrees(np.stack([z, x, y], axis=1))


FRAMES_PER_CHUNK = 2048  # MOTION rows formatted at a time: the text is never whole in memory


def to_bvh(animation: Animation, mm_per_unit: float = MM_PER_UNIT) -> str:
    """The animation as the text of a BVH file."""
    return "".join(bvh_chunks(animation, mm_per_unit))


def bvh_chunks(animation: Animation, mm_per_unit: float = MM_PER_UNIT) -> Iterator[str]:
    """The text of the BVH file in pieces: the hierarchy, then FRAMES_PER_CHUNK motion rows at a time."""
    yield bvh_header(animation.skeleton, animation.frames, animation.fps, mm_per_unit)
    yield from bvh_motion(animation, mm_per_unit)


def bvh_header(skeleton: tuple[SkeletonJoint, ...], frames: int, fps: float, mm_per_unit: float = MM_PER_UNIT) -> str:
    """HIERARCHY (every joint, depth first; lengths in units of `mm_per_unit` mm) and the MOTION header for
    `frames` frames at `fps`."""
    children = _children(skeleton)
    lines = ["HIERARCHY"]

    def emit(joint: SkeletonJoint, depth: int) -> None:
        pad = "  " * depth
        offset = " ".join(f"{v / mm_per_unit:.6g}" for v in joint.offset_mm)
        lines.append(f"{pad}{'ROOT' if joint.parent is None else 'JOINT'} {joint.name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset}")
        if joint.parent is None:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        kids = children.get(joint.name, [])
        for child in kids:
            emit(child, depth + 1)
        if not kids:
            end = joint.end_site_mm or (0.0, 0.0, 0.0)
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {' '.join(f'{v / mm_per_unit:.6g}' for v in end)}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    for root in children[None]:
        emit(root, 0)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.9f}"]  # 6 places: Blender reads 30.0003 fps
    return "\n".join(lines) + "\n"


def bvh_motion(animation: Animation, mm_per_unit: float = MM_PER_UNIT) -> Iterator[str]:
    """The MOTION rows of the animation's frames (the root's position, then every joint's ZXY angles in
    the hierarchy's order), FRAMES_PER_CHUNK rows at a time."""
    order = _depth_first(animation.skeleton)
    root_position = np.array(order[0].offset_mm) / mm_per_unit
    for start in range(0, animation.frames, FRAMES_PER_CHUNK):
        rows = slice(start, start + FRAMES_PER_CHUNK)
        columns = [euler_zxy_deg(animation.rotations[joint.name][rows]) for joint in order]
        motion = np.concatenate([np.broadcast_to(root_position, (len(columns[0]), 3)), *columns], axis=1)
        yield "".join(" ".join(f"{v:.4f}" for v in row) + "\n" for row in motion)


def _children(skeleton: tuple[SkeletonJoint, ...]) -> dict[str | None, list[SkeletonJoint]]:
    children: dict[str | None, list[SkeletonJoint]] = {}
    for joint in skeleton:
        children.setdefault(joint.parent, []).append(joint)
    return children


def _depth_first(skeleton: tuple[SkeletonJoint, ...]) -> list[SkeletonJoint]:
    """The joints in the order the hierarchy lists them (their channels' order in a MOTION row)."""
    children, order = _children(skeleton), []
    pending = list(reversed(children[None]))
    while pending:
        joint = pending.pop()
        order.append(joint)
        pending += reversed(children.get(joint.name, []))
    return order
