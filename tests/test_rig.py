"""Rig files: the default rigs load; every invalid case gets a one-line message naming the key."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import CALIBRATION_DIR, RigError, load_rig, rig_from_toml

DEFAULT = (CALIBRATION_DIR / "upper-body-8.toml").read_text()


def test_default_rigs_load_by_name():
    full = load_rig("upper-body-8")
    assert len(full.joints) == 8 and set(full.arms) == {"right", "left"}
    assert {j.model.name for j in full.joints} == {"XL430-W250"}
    small = load_rig("arm-torso-4")
    assert small.roles == ("right_shoulder_pitch", "right_shoulder_roll", "right_elbow", "waist_yaw")
    assert load_rig(CALIBRATION_DIR / "arm-torso-4.toml").joints == small.joints


def test_ticks_both_ways():
    joint = load_rig("upper-body-8").joints[1]  # direction −1
    angles = np.radians([joint.min_deg, 0.0, 30.0, joint.max_deg])
    ticks = joint.to_ticks(angles)
    low, high = joint.tick_limits()
    assert np.all((ticks >= low) & (ticks <= high))
    assert np.allclose(joint.from_ticks(ticks), angles, atol=2 * math.pi / 4096)
    assert joint.to_ticks(np.array([0.0]))[0] == joint.zero_tick
    with pytest.raises(ValueError, match="outside its limits"):
        joint.to_ticks(np.radians([joint.max_deg + 1]))


def edit(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text
    return text.replace(old, new, count)


@pytest.mark.parametrize("change, message", [
    (lambda t: edit(t, 'model = "XL430-W250"', 'model = "XL999"'), "joints[0] ('r_shoulder_pitch').model: unknown servo model 'XL999'"),
    (lambda t: edit(t, "id = 2\n", "id = 1\n"), "servo ID 1 is used by both 'r_shoulder_pitch' and 'r_shoulder_roll'"),
    (lambda t: edit(t, "max_deg = 135.0", "max_deg = 200.0"), "max_deg: 200 deg is tick 4324, outside XL430-W250's range 0–4095"),
    (lambda t: edit(t, "max_velocity_dps = 240.0", "max_velocity_dps = 900.0"), "max_velocity_dps: 900 deg/s is outside"),
    (lambda t: re.sub(r'\[\[joints\]\]\nname = "r_elbow"(.*\n){11}', "", t), "the right arm is missing right_elbow"),
    (lambda t: edit(t, "min_deg = -45.0", 'min_deg = "-45deg"'), "min_deg: must be a finite number in deg (got '-45deg')"),
    (lambda t: edit(t, "rest_deg = 0.0", "rest_deg = 170.0"), "rest_deg: 170 deg is outside its limits"),
    (lambda t: edit(t, "baud = 1000000", "baud = 1000001"), "bus.baud: 1000001 is not a Dynamixel baud rate"),
    (lambda t: edit(t, "protocol = 2.0", "protocol = 1.0"), "bus.protocol: only Protocol 2.0"),
    (lambda t: edit(t, "direction = 1\n", "direction = 2\n"), "direction: must be 1 or -1"),
    (lambda t: edit(t, "control_hz = 50.0", "control_hz = 0.0"), "bus.control_hz: 0 Hz is outside 10…1000"),
    (lambda t: edit(t, "[arms.left]", "[arms.lefty]"), "arms.lefty: unknown key"),
    (lambda t: edit(t, 'role = "waist_yaw"', 'role = "tail_wag"'), "'tail_wag' is not one of"),
    (lambda t: edit(t, "upper_arm_mm = 110.0\n", ""), "arms.right.upper_arm_mm: missing"),
    (lambda t: edit(t, "max_velocity_dps = 240.0", "max_velocity_rpm = 40.0"), "max_velocity_rpm: unknown key"),
    (lambda t: edit(t, "[bus]", "[bus\n"), "not valid TOML"),
])
def test_invalid_rig_files(change, message):
    with pytest.raises(RigError) as caught:
        rig_from_toml(change(DEFAULT), "my-rig.toml")
    text = str(caught.value)
    assert text.startswith("my-rig.toml: ") and message in text and "\n" not in text


def test_missing_rig_from_the_cli(capsys):
    assert main(["retarget", "--rig", "nope"]) == 2
    assert "nope: no such rig file (default rigs: arm-torso-4, upper-body-8)" in capsys.readouterr().err


def test_rig_files_are_packaged_with_the_project():
    assert CALIBRATION_DIR.resolve() == (Path(__file__).resolve().parents[1] / "calibration").resolve()
