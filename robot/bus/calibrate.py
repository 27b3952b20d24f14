"""Hand-guided calibration: with torque off the user moves each joint; zero, direction and limits are
read from the servo and written back into the rig file (robot.rig.rig_file: the rest of it and its comments kept).

For each joint: (1) hold it at its zero pose → zero_tick; (2) move it a little in the positive
direction of its role (docs/rig-file.md) → direction; (3) to the end of its safe range on one side,
(4) then the other → min_deg / max_deg (in joint degrees, rounded inward to 0.5°).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..dynamixel.control_table import PRESENT_POSITION
from ..dynamixel.models import ticks_to_degrees
from ..rig import Joint, Rig
from ..rig.rig_file import edit_rig_file, set_joint_values
from .driver import BusError, DynamixelBus

MIN_DIRECTION_TICKS = 20  # the "a little in the positive direction" move must be at least this

POSITIVE = {"shoulder_pitch": "raise the arm forward", "shoulder_roll": "lift the arm out to its side",
            "elbow": "bend the elbow", "waist_yaw": "turn the torso to the robot's left",
            "waist_roll": "lean the torso to the robot's right", "head_pitch": "nod the head down"}


@dataclass(frozen=True)
class JointCalibration:
    name: str
    zero_tick: int
    direction: int
    min_deg: float
    max_deg: float


def calibrate_joint(
    bus: DynamixelBus, joint: Joint, prompt: Callable[[str, Callable[[], float]], None]
) -> JointCalibration:
    """Guide the user through one joint; `prompt(text, live_reading)` returns when the user is ready."""
    bus.torque(False, [joint])

    def ticks() -> int:
        return bus.read_items(PRESENT_POSITION, 4, [joint], signed=True)[joint.servo_id]

    part = joint.role.split("_", 1)[1] if joint.role.startswith(("right_", "left_")) else joint.role
    prompt(f"{joint.name}: hold it at its zero pose (arms hanging, torso and head straight), then Enter", ticks)
    zero = ticks()
    prompt(f"{joint.name}: move it a little the positive way ({POSITIVE[part]}), then Enter", ticks)
    moved = ticks() - zero
    if abs(moved) < MIN_DIRECTION_TICKS:
        raise BusError(f"servo {joint.servo_id} ({joint.name}) moved only {moved} ticks: move it further and retry")
    direction = 1 if moved > 0 else -1
    prompt(f"{joint.name}: move it to one end of its safe range, then Enter", ticks)
    first = ticks()
    prompt(f"{joint.name}: now to the other end of its safe range, then Enter", ticks)
    second = ticks()
    degrees = sorted(ticks_to_degrees(direction * (t - zero)) for t in (first, second))
    low, high = _inward(degrees[0], up=True), _inward(degrees[1], up=False)
    if not low < high:
        raise BusError(f"servo {joint.servo_id} ({joint.name}): the two ends of its range are the same")
    return JointCalibration(joint.name, int(zero), direction, low, high)


def _inward(value: float, up: bool) -> float:
    half = value * 2
    return (int(half) + (1 if up and half > int(half) else 0) - (1 if not up and half < int(half) else 0)) / 2


def write_calibration(path: Path, calibration: JointCalibration) -> Rig:
    """Write the joint's zero, direction and limits into its [[joints]] table of the rig file (found by
    name; comments and layout kept; validated; atomic, the old file kept as .bak). Returns the new rig."""
    values = {"zero_tick": calibration.zero_tick, "direction": calibration.direction,
              "min_deg": float(calibration.min_deg), "max_deg": float(calibration.max_deg)}
    return edit_rig_file(path, lambda doc: set_joint_values(doc, calibration.name, values, str(path)))
