"""The physical twin (robot/sim/twin.py, motor.py) against the datasheets and the physics it claims."""

import math

import numpy as np
import pytest
from midi_dancer.robot.dynamixel.control_table import OVERLOAD
from midi_dancer.robot.dynamixel.motor import DRIVES
from midi_dancer.robot.rig import RigError, load_rig, rig_from_toml
from midi_dancer.robot.sim.server import simulated_bus

mujoco = pytest.importorskip("mujoco")

TORQUE, GOAL, P_GAIN, I_GAIN, D_GAIN, FF1 = 64, 116, 84, 82, 80, 90
G = 9.81
DATASHEET = {  # e-manual specification tables: stall torque N·m, no-load rpm, at the rated voltage
    "XL430-W250": (1.4, 57.0), "XM430-W350": (4.1, 46.0), "XL330-M288": (0.52, 103.0)}


def head_rig(model: str, head_kg: float = 0.0, head_com_mm: float = 100.0, extra: str = "") -> object:
    """One servo on a head-pitch axis carrying a point-like mass `head_com_mm` from the axis (up at 0°,
    forward and level at 90°)."""
    return rig_from_toml(f"""
name = "one-{model}"
[bus]
baud = 1000000
[physics]
head_kg = {head_kg}
head_com_mm = {head_com_mm}
torso_kg = 0.5
{extra}
[[joints]]
name = "head"
role = "head_pitch"
id = 1
model = "{model}"
zero_tick = 2048
direction = 1
min_deg = -170.0
max_deg = 170.0
max_velocity_dps = 200.0
max_acceleration_dps2 = 2000.0
rest_deg = 0.0
""", "<test>")


def degrees_of(servo) -> float:
    return (servo.motor - 2048) * 360 / 4096


def start(rig, at_deg: float = 0.0):
    sim = simulated_bus(rig, physics=True)
    servo = next(iter(sim.bus.servos.values()))
    if at_deg:
        servo.motor = 2048 + at_deg * 4096 / 360
        sim.twin.place(servo.servo_id, servo.motor)
    return sim, servo


def write(servo, address: int, value: int, size: int = 4) -> None:
    assert servo.write(address, int(value).to_bytes(size, "little", signed=True)) == 0


def run(sim, seconds: float, every_s: float = 0.001) -> list[float]:
    """Advance the simulator by `seconds`; the first servo's angle (degrees) every `every_s`."""
    servo = next(iter(sim.bus.servos.values()))
    out, t0 = [], sim.time_s
    for k in range(1, round(seconds / every_s) + 1):
        sim.advance(t0 + k * every_s)
        out.append(degrees_of(servo))
    return out


@pytest.mark.parametrize("model", sorted(DATASHEET))
def test_no_load_speed_is_the_datasheets(model):
    sim, servo = start(head_rig(model))
    write(servo, TORQUE, 1, 1)
    write(servo, GOAL, servo.motor + 2000)  # 176° away: the output saturates for the first 0.2 s even at 103 rpm
    angles = np.array(run(sim, 0.15))
    rpm = np.diff(angles[-50:]).mean() * 1000 / 360 * 60
    assert rpm == pytest.approx(DATASHEET[model][1], rel=0.05)
    assert servo.get("present_velocity") * 0.229 == pytest.approx(rpm, rel=0.05)


@pytest.mark.parametrize("model", sorted(DATASHEET))
@pytest.mark.parametrize("share, lifts", [(0.95, True), (1.05, False)])
def test_stall_torque_is_the_datasheets(model, share, lifts):
    """A level lever whose weight is 95 % of the stall torque is lifted; one of 105 % is not."""
    stall = DATASHEET[model][0]
    mass = share * stall / (G * 0.1)
    sim, servo = start(head_rig(model, head_kg=mass, head_com_mm=100.0), at_deg=90.0)
    write(servo, TORQUE, 1, 1)
    write(servo, GOAL, 2048)  # up toward 0°: 90° of error saturates the output
    angles = run(sim, 0.3)
    moved = angles[-1] - 90.0
    assert (moved < -2.0) if lifts else (moved > -0.2), f"{model} at {share:.0%} of stall: moved {moved:+.1f}°"


def test_gravity_sags_proportional_control_and_the_i_gain_removes_it():
    stall = DATASHEET["XL430-W250"][0]
    load_nm = 0.3 * stall
    sim, servo = start(head_rig("XL430-W250", head_kg=load_nm / (G * 0.1)), at_deg=90.0)
    write(servo, TORQUE, 1, 1)
    p_only = run(sim, 1.0)[-1]
    kpp = servo.get("position_p_gain") / 128  # PWM per tick
    expected_sag = load_nm / (stall * 1.08 * kpp / 885) * 360 / 4096  # the error that makes the torque (friction 8 %)
    assert p_only - 90.0 == pytest.approx(expected_sag, abs=0.5 * expected_sag)  # friction holds part of it
    assert p_only - 90.0 > 0.5  # it sags down (toward larger pitch)
    write(servo, I_GAIN, 2000, 2)
    with_i = run(sim, 3.0)[-1]
    assert abs(with_i - 90.0) < 0.1 < abs(p_only - 90.0) / 5


def test_velocity_feed_forward_removes_the_tracking_lag():
    """A profiled move at 60 °/s: P control trails by the back-EMF's share; the 1st feed-forward gain pulls it in."""
    def lag(ff1: int) -> float:
        sim, servo = start(head_rig("XL430-W250"))
        write(servo, TORQUE, 1, 1)
        write(servo, FF1, ff1, 2)
        write(servo, 112, round(10 / 0.229))  # Profile Velocity 10 rpm = 60 °/s
        write(servo, 108, 0)
        write(servo, GOAL, 2048 + 1024)
        run(sim, 0.6)
        return abs(servo.traj - servo.motor) * 360 / 4096

    no_ff = lag(0)
    assert no_ff > 2.0  # back-EMF and gear friction at 60 °/s need ~24 % duty: 210 PWM = 42 ticks at KPP 5
    assert lag(0) > lag(600) > lag(1200)
    assert lag(1200) < no_ff / 4  # 1200/4 × 0.68 ticks/ms = 205 PWM: what the speed and the friction take


def test_present_current_and_load_read_the_motor():
    def holding(model: str) -> tuple[int, float]:
        stall = DATASHEET[model][0]
        sim, servo = start(head_rig(model, head_kg=0.5 * stall / (G * 0.1)), at_deg=90.0)
        write(servo, TORQUE, 1, 1)
        write(servo, I_GAIN, 3000, 2)
        run(sim, 2.0)
        servo.advance(servo.time_s)
        return servo.get("present_load" if model == "XL430-W250" else "present_current"), servo.get("present_pwm")

    # Holding up half the stall torque (toward lower ticks: negative), give or take the gears' static friction
    # (8 % of stall); XL430 reports 0.1 % of its peak torque (stall + friction), XM430 2.69 mA units.
    load, pwm = holding("XL430-W250")
    assert 1000 * 0.42 / 1.08 <= -load <= 1000 * 0.58 / 1.08
    assert pwm < 0
    current, _ = holding("XM430-W350")
    assert 2.3 * 0.42 / 1.08 <= -current * 0.00269 <= 2.3 * 0.58 / 1.08


def test_a_load_beyond_stall_is_an_overload():
    stall = DATASHEET["XL330-M288"][0]
    sim, servo = start(head_rig("XL330-M288", head_kg=1.2 * stall / (G * 0.1)), at_deg=90.0)
    write(servo, TORQUE, 1, 1)
    write(servo, GOAL, 2048)  # lift it: the output saturates, and the weight wins slowly
    run(sim, 0.8)
    assert servo.hardware_error & OVERLOAD == 0
    run(sim, 0.4)  # past a second of saturation
    assert servo.hardware_error & OVERLOAD
    assert not servo.torque  # Overload is in the default Shutdown mask


def test_torque_off_lets_gravity_have_the_arm():
    sim, servo = start(head_rig("XL430-W250", head_kg=0.6, head_com_mm=100.0), at_deg=90.0)
    angles = run(sim, 0.5)
    assert angles[-1] > 120  # it falls (friction is 8 % of 1.4 N·m; the weight is 0.59 N·m)


def test_the_arm_model_carries_its_weight_where_the_rig_says():
    """The shoulder's gravity torque with the arm level forward is the sum of its links' moments."""
    rig = load_rig("upper-body-8")
    sim = simulated_bus(rig, physics=True)
    twin = sim.twin
    twin.data.qpos[:] = 0.0
    twin.data.joint("r_shoulder_pitch").qpos = math.radians(90)  # level, forward
    mujoco.mj_forward(twin.model, twin.data)
    arm, load = rig.arms["right"], rig.load
    l1, l2 = arm.upper_arm_mm / 1000, arm.forearm_mm / 1000
    upper = DRIVES["XL430-W250"].mass_kg + 0.025
    expected = G * (upper * 0.6 * l1 + load.forearm_kg * (l1 + l2 / 2))
    assert abs(twin.gravity_torques_nm()["r_shoulder_pitch"]) == pytest.approx(expected, rel=0.02)
    twin.data.joint("r_elbow").qpos = math.radians(90)  # forearm up: its moment arm is the upper arm only
    mujoco.mj_forward(twin.model, twin.data)
    expected_bent = G * (upper * 0.6 * l1 + load.forearm_kg * l1)
    assert abs(twin.gravity_torques_nm()["r_shoulder_pitch"]) == pytest.approx(expected_bent, rel=0.02)


def test_the_physics_table_is_checked():
    with pytest.raises(RigError, match=r"physics.payload_kg: must be a finite number in kg"):
        head_rig("XL430-W250", extra='payload_kg = "heavy"')
    with pytest.raises(RigError, match=r"physics.mass: unknown key"):
        head_rig("XL430-W250", extra="mass = 1.0")
