"""Analytic arm IK in the manner of IKAN (Tolani, Goswami & Badler 2000): shoulder 3 DoF + elbow 1 DoF.

The elbow angle follows from the shoulder–wrist distance (law of cosines). The elbow then lies on a
circle about the shoulder→wrist axis; the swivel angle picks the point on it. We measure the swivel
from the direction "down, a little outward" projected onto the circle's plane — a natural,
relaxed elbow — and keep it fixed, so it changes continuously along any path that does not pass
straight through the shoulder's vertical. The shoulder rotation is the frame built from the upper arm
and the elbow's hinge axis. Targets out of reach (or inside the minimum reach) go to the nearest
reachable point and are counted. The elbow flexes 0…`MAX_ELBOW_DEG`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_ELBOW_DEG = 150.0
SWIVEL_OUTWARD = 0.35  # how much "outward" is mixed into "down" for the elbow's rest direction
REACH_MARGIN = 1e-6


@dataclass(frozen=True)
class ArmIK:
    shoulder_rotation: np.ndarray  # (k, 3, 3) rotation of the upper arm from its rest pose
    elbow_flexion_rad: np.ndarray  # (k,)
    elbow_position: np.ndarray  # (k, 3)
    out_of_reach: np.ndarray  # (k,) bool


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def solve_arm(shoulder: np.ndarray, targets: np.ndarray, upper: float, fore: float, side: float) -> ArmIK:
    """Wrist targets (k, 3) mm for an arm at `shoulder` (3,); side −1 right arm, +1 left arm."""
    d_vec = targets - shoulder
    d = np.linalg.norm(d_vec, axis=1)
    max_elbow = np.radians(MAX_ELBOW_DEG)
    d_min = np.sqrt(upper**2 + fore**2 + 2 * upper * fore * np.cos(max_elbow)) + REACH_MARGIN
    d_max = (upper + fore) * (1 - REACH_MARGIN)
    out = (d < d_min) | (d > d_max)
    n = _unit(d_vec)
    d = np.clip(d, d_min, d_max)
    wrist = shoulder + n * d[:, None]
    # Elbow flexion: 0 = straight, from |W − S|² = L1² + L2² + 2 L1 L2 cos(flexion).
    flexion = np.arccos(np.clip((d**2 - upper**2 - fore**2) / (2 * upper * fore), -1.0, 1.0))
    # Angle at the shoulder between the upper arm and the shoulder→wrist axis.
    alpha = np.arccos(np.clip((upper**2 + d**2 - fore**2) / (2 * upper * d), -1.0, 1.0))
    reference = _unit(np.array([side * SWIVEL_OUTWARD, -1.0, -0.2]))  # down, out, slightly back
    u = reference - (n @ reference)[:, None] * n
    u = _unit(np.where(np.linalg.norm(u, axis=1, keepdims=True) > 1e-6, u, np.array([0.0, 0.0, -1.0])))
    elbow = shoulder + n * (upper * np.cos(alpha))[:, None] + u * (upper * np.sin(alpha))[:, None]
    bone = _unit(elbow - shoulder)  # rest: (0, −1, 0)
    forearm = _unit(wrist - elbow)
    hinge = np.cross(forearm, bone)  # rest hinge: +x (flexion about +x swings the forearm forward)
    straight = np.linalg.norm(hinge, axis=1) < 1e-9
    fallback = np.cross(bone, np.array([0.0, 0.0, 1.0]))
    hinge = _unit(np.where(straight[:, None], np.where(np.linalg.norm(fallback, axis=1, keepdims=True) > 1e-9,
                                                       fallback, np.array([1.0, 0.0, 0.0])), hinge))
    third = np.cross(hinge, -bone)
    rotation = np.stack([hinge, -bone, third], axis=2)  # columns: the rest x, y, z axes after rotation
    return ArmIK(rotation, flexion, elbow, out)


def elbow_rotation(flexion: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotation of the forearm about the elbow's hinge (+x): the forearm swings forward."""
    c, s = np.cos(flexion), np.sin(flexion)
    zeros, ones = np.zeros_like(c), np.ones_like(c)
    # Rotation about x by −flexion: (0, −1, 0) → (0, −cos, +sin): forward (+z) as it bends.
    return np.stack([np.stack([ones, zeros, zeros], -1), np.stack([zeros, c, s], -1),
                     np.stack([zeros, -s, c], -1)], axis=1)
