"""Closed-form kinematics of a 3-DoF arm: shoulder pitch, shoulder roll, elbow (vectorised).

Conventions (radians, body frame mm: x to the robot's left, y up, z forward; the arm hangs along −y at
zero): pitch + raises the arm forward; roll + lifts it out to the side (−x for the right arm, +x for the
left); elbow ≥ 0 bends the forearm forward. The wrist relative to the shoulder:
    q = R_x(−pitch) · R_z(side · roll) · (0, −L1 − L2·cos(elbow), L2·sin(elbow)),   side = −1 right, +1 left.
Inverse: the elbow from the distance, the roll from x, the pitch from the y–z angle. Targets out of
reach go to the nearest reachable point along the same direction and are counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rigs import Arm

REACH_MARGIN = 1e-6  # fraction of the reach kept off the singular fully-stretched pose


def _side(arm: Arm) -> float:
    return -1.0 if arm.side == "right" else 1.0


def forward(arm: Arm, angles: np.ndarray) -> np.ndarray:
    """Wrist positions (k, 3) in mm (body frame) of joint angles (k, 3): pitch, roll, elbow in radians."""
    angles = np.atleast_2d(angles)
    pitch, roll, elbow = angles[:, 0], angles[:, 1], angles[:, 2]
    l1, l2 = arm.upper_arm_mm, arm.forearm_mm
    a = -l1 - l2 * np.cos(elbow)
    b = l2 * np.sin(elbow)
    phi = _side(arm) * roll
    x, y, z = -a * np.sin(phi), a * np.cos(phi), b
    psi = -pitch
    out = np.stack([x, y * np.cos(psi) - z * np.sin(psi), y * np.sin(psi) + z * np.cos(psi)], axis=1)
    return out + np.asarray(arm.shoulder_mm)


@dataclass(frozen=True)
class IKResult:
    angles: np.ndarray  # (k, 3) pitch, roll, elbow, radians (pitch unwrapped: continuous)
    unreachable: np.ndarray  # (k,) bool: the target was moved to the nearest reachable point


def inverse(arm: Arm, targets: np.ndarray) -> IKResult:
    """Joint angles reaching wrist targets (k, 3) mm, body frame."""
    q = np.atleast_2d(targets) - np.asarray(arm.shoulder_mm)
    l1, l2 = arm.upper_arm_mm, arm.forearm_mm
    d = np.linalg.norm(q, axis=1)
    d_min, d_max = abs(l1 - l2) + REACH_MARGIN * (l1 + l2), (l1 + l2) * (1 - REACH_MARGIN)
    unreachable = (d < d_min) | (d > d_max)
    scale = np.clip(d, d_min, d_max) / np.maximum(d, 1e-12)
    q = np.where(d[:, None] > 1e-12, q * scale[:, None], np.array([0.0, -d_min, 0.0]))
    d = np.clip(d, d_min, d_max)
    elbow = np.arccos(np.clip((d * d - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0))
    a = -l1 - l2 * np.cos(elbow)
    b = l2 * np.sin(elbow)
    sin_phi = q[:, 0] / -a
    unreachable |= np.abs(sin_phi) > 1 + 1e-9
    phi = np.arcsin(np.clip(sin_phi, -1.0, 1.0))
    y_local = a * np.cos(phi)
    psi = np.arctan2(q[:, 2], q[:, 1]) - np.arctan2(b, y_local)
    pitch = np.unwrap(-psi)
    pitch -= 2 * np.pi * np.round(pitch[0] / (2 * np.pi)) if len(pitch) else 0.0
    return IKResult(np.stack([pitch, _side(arm) * phi, elbow], axis=1), unreachable)
