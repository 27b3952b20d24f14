"""The physical twin: the rig's links with mass and inertia under gravity, driven by its servos' motors (MuJoCo).

`rig_mjcf(rig)` writes the rig as an MJCF model (metres, kilograms; the robot's body frame — x to its left,
y up, z forward — turned so that y is MuJoCo's up axis z): the waist joints below the shoulder line, a
torso, each arm as shoulder pitch → shoulder roll → upper arm → elbow → forearm with a payload at the wrist,
and the head on its pitch axis. Each joint carries its servo's rotor inertia (`armature`) and gear friction
(`frictionloss`); the masses come from the rig file's `[physics]` table (`RigLoad`), defaulting to the
servos' own masses and light brackets. Joint signs follow robot/kinematics.py, so a joint angle here is the
rig's joint angle.

`PhysicalTwin` steps that model in lock-step with the simulated servos: every 1 ms the servos' firmware
computes a PWM (robot/sim/motor.py), the twin turns it into motor torque from the shaft's present speed,
integrates `SUBSTEPS` physics steps, and writes the true shaft angle, speed and torque back into each servo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from midi_dancer.planner.errors import MidiDancerError

from ..dynamixel.models import TICKS_PER_REV
from ..rig import SIDES, Joint, Rig
from .motor import DRIVES, Motor
from .servo import STEP_S, SimServo

SUBSTEPS = 2  # physics steps per 1 ms firmware period
BRACKET_KG = 0.025  # a servo's bracket and horn (the default upper arm: the elbow servo + this)
UPPER_ARM_COM = 0.6  # the upper arm's centre of mass, as a share of its length from the shoulder
RADS_PER_TICK = 2 * math.pi / TICKS_PER_REV


class PhysicsError(MidiDancerError):
    """The physical twin cannot run (MuJoCo missing, or a model it refuses)."""


def require_physics():
    """The mujoco module, or a PhysicsError saying how to get it (checked before a simulator starts)."""
    try:
        import mujoco
    except ImportError:
        raise PhysicsError("the physical twin (--physics) needs MuJoCo: pip install mujoco") from None
    return mujoco


def _xyz(*values_m: float) -> str:
    return " ".join(f"{v:.6g}" for v in values_m)


def _rod_inertia(mass_kg: float, length_m: float) -> str:
    """diaginertia of a thin rod along y about its centre (a floor for MuJoCo on the long axis)."""
    across = max(mass_kg * length_m * length_m / 12.0, 1e-7)
    return _xyz(across, max(across * 0.05, 1e-7), across)


def _joint_xml(joint: Joint | None, axis: tuple[float, float, float], friction: float) -> str:
    if joint is None:
        return ""
    motor = Motor(DRIVES[joint.model.name], friction)
    return (f'<joint name="{joint.name}" type="hinge" axis="{_xyz(*axis)}" armature="{motor.armature_kg_m2:.6g}" '
            f'frictionloss="{motor.friction_nm:.6g}"/>')


def _inertial(mass_kg: float, com_m: tuple[float, float, float], inertia: str) -> str:
    return f'<inertial pos="{_xyz(*com_m)}" mass="{max(mass_kg, 1e-6):.6g}" diaginertia="{inertia}"/>'


def rig_mjcf(rig: Rig) -> str:
    """The rig as an MJCF document (see the module docstring)."""
    load = rig.load
    waist_m = load.waist_to_shoulders_mm / 1000.0
    friction = load.friction
    parts = [f'<mujoco model="{rig.name}">',
             '<compiler angle="radian"/>',
             f'<option timestep="{STEP_S / SUBSTEPS:.6g}" integrator="implicitfast" gravity="0 0 -9.81"/>',
             '<worldbody>',
             f'<body name="base" pos="0 0 {waist_m:.6g}" quat="0.70710678 0.70710678 0 0">',
             '<geom type="cylinder" size="0.04 0.01" pos="0 -0.01 0" quat="0.70710678 0.70710678 0 0" '
             'contype="0" conaffinity="0"/>',
             '<body name="torso">',
             _joint_xml(rig.joint("waist_yaw"), (0, 1, 0), friction),
             _joint_xml(rig.joint("waist_roll"), (0, 0, 1), friction),
             _inertial(load.torso_kg, (0, waist_m / 2, 0), _rod_inertia(load.torso_kg, max(waist_m, 0.05))),
             f'<geom type="capsule" fromto="0 0 0 0 {waist_m:.6g} 0" size="0.02" contype="0" conaffinity="0" '
             'mass="0"/>']
    for side in SIDES:
        arm = rig.arms.get(side)
        if arm is None:
            continue
        sx, sy, sz = (v / 1000.0 for v in arm.shoulder_mm)
        l1, l2 = arm.upper_arm_mm / 1000.0, arm.forearm_mm / 1000.0
        pitch, roll, elbow = (rig.joint(f"{side}_{part}") for part in ("shoulder_pitch", "shoulder_roll", "elbow"))
        sign = -1.0 if side == "right" else 1.0
        upper_kg = load.upper_arm_kg if load.upper_arm_kg is not None else (
            DRIVES[elbow.model.name].mass_kg + BRACKET_KG if elbow is not None else BRACKET_KG)
        fore_kg = load.forearm_kg + load.payload_kg
        fore_com = (load.forearm_kg * l2 / 2 + load.payload_kg * l2) / fore_kg if fore_kg > 0 else l2 / 2
        parts += [
            f'<geom type="capsule" fromto="0 {waist_m:.6g} 0 {sx:.6g} {waist_m + sy:.6g} {sz:.6g}" size="0.012" '
            'contype="0" conaffinity="0" mass="0"/>',
            f'<body name="{side}_shoulder" pos="{_xyz(sx, waist_m + sy, sz)}">',
            _joint_xml(pitch, (-1, 0, 0), friction),
            _inertial(1e-3, (0, 0, 0), "1e-7 1e-7 1e-7"),
            f'<body name="{side}_upper_arm">',
            _joint_xml(roll, (0, 0, sign), friction),
            _inertial(upper_kg, (0, -UPPER_ARM_COM * l1, 0), _rod_inertia(upper_kg, l1)),
            f'<geom type="capsule" fromto="0 0 0 0 {-l1:.6g} 0" size="0.015" contype="0" conaffinity="0" mass="0"/>',
            f'<body name="{side}_forearm" pos="0 {-l1:.6g} 0">',
            _joint_xml(elbow, (-1, 0, 0), friction),
            _inertial(fore_kg, (0, -fore_com, 0), _rod_inertia(fore_kg, l2)),
            f'<geom type="capsule" fromto="0 0 0 0 {-l2:.6g} 0" size="0.012" contype="0" conaffinity="0" mass="0"/>',
            f'<site name="{side}_wrist" pos="0 {-l2:.6g} 0"/>',
            '</body></body></body>',
        ]
    head = rig.joint("head_pitch")
    if head is not None or load.head_kg > 0:
        head_m = load.head_com_mm / 1000.0
        parts += [f'<body name="head" pos="0 {waist_m:.6g} 0">',
                  _joint_xml(head, (1, 0, 0), friction),
                  _inertial(load.head_kg, (0, head_m, 0), _rod_inertia(load.head_kg, 0.08)),
                  f'<geom type="sphere" size="0.04" pos="0 {max(head_m, 0.04):.6g} 0" contype="0" conaffinity="0" '
                  'mass="0"/>',
                  '</body>']
    parts += ['</body></body></worldbody></mujoco>']
    return "\n".join(p for p in parts if p)


@dataclass
class _Drive:
    """One servo as the twin sees it: where its joint is in the model, and its motor."""

    servo: SimServo
    joint: Joint
    qpos: int
    dof: int
    motor: Motor


class PhysicalTwin:
    """The rig's dynamics, stepped with its simulated servos (`step` once per 1 ms firmware period)."""

    def __init__(self, rig: Rig, servos: dict[int, SimServo]) -> None:
        mujoco = require_physics()
        self._mj = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_string(rig_mjcf(rig))
        except ValueError as exc:
            raise PhysicsError(f"{rig.source}: MuJoCo refused the rig's model: {exc}") from None
        self.data = mujoco.MjData(self.model)
        self.drives: list[_Drive] = []
        for joint in rig.joints:
            model_joint = self.model.joint(joint.name)
            servo = servos[joint.servo_id]
            drive = _Drive(servo, joint, int(model_joint.qposadr[0]), int(model_joint.dofadr[0]),
                           Motor(DRIVES[joint.model.name], rig.load.friction))
            self.drives.append(drive)
            servo.physical = True
            self.data.qpos[drive.qpos] = self._angle(drive, servo.motor)
        mujoco.mj_forward(self.model, self.data)

    @staticmethod
    def _angle(drive: _Drive, ticks: float) -> float:
        return (ticks - drive.joint.zero_tick) * drive.joint.direction * RADS_PER_TICK

    def step(self) -> None:
        """One firmware period: each servo's PWM → motor torque → `SUBSTEPS` physics steps → the servos' shafts."""
        data, qvel, force = self.data, self.data.qvel, self.data.qfrc_applied
        for drive in self.drives:
            if drive.servo.hand_position is not None:  # torque off, someone holds the joint: it goes where moved
                data.qpos[drive.qpos] = self._angle(drive, drive.servo.hand_position)
                qvel[drive.dof] = 0.0
        torques = [0.0] * len(self.drives)
        for _ in range(SUBSTEPS):
            for k, drive in enumerate(self.drives):
                servo, direction = drive.servo, drive.joint.direction
                if not servo.torque:  # the inverter is off: the shaft is free but for friction
                    torques[k] = 0.0
                else:
                    speed = qvel[drive.dof] * direction  # the servo's own sense of rotation
                    torques[k] = drive.motor.torque_nm(servo.drive_pwm, speed, servo.supply_volts(),
                                                       servo.current_limit_a())
                force[drive.dof] = torques[k] * direction
            self._mj.mj_step(self.model, data)
        for k, drive in enumerate(self.drives):
            direction, joint = drive.joint.direction, drive.joint
            ticks = joint.zero_tick + direction * data.qpos[drive.qpos] / RADS_PER_TICK
            drive.servo.moved_by_physics(float(ticks), float(direction * qvel[drive.dof] / RADS_PER_TICK), torques[k],
                                         drive.motor, STEP_S)

    def gravity_torques_nm(self) -> dict[str, float]:
        """Each joint's gravity torque in the present pose (N·m, in the joint's sense)."""
        return {d.joint.name: float(self.data.qfrc_bias[d.dof]) for d in self.drives}


def torque_demand_nm(rig: Rig, times_s, angles_rad) -> dict[str, float]:
    """Each joint's peak torque (N·m) a trajectory asks of its servo on the twin: inverse dynamics of the
    rig's links (inertia, coupling, gravity), the rotor's inertia, the gears' friction. `angles_rad` is
    (k, joints) in rig joint order, sampled at `times_s`."""
    import numpy as np

    mujoco = require_physics()
    model = mujoco.MjModel.from_xml_string(rig_mjcf(rig))
    data = mujoco.MjData(model)
    t = np.asarray(times_s, dtype=np.float64)
    q = np.asarray(angles_rad, dtype=np.float64)
    velocity = np.gradient(q, t, axis=0)
    acceleration = np.gradient(velocity, t, axis=0)
    columns = [(int(model.joint(j.name).qposadr[0]), int(model.joint(j.name).dofadr[0])) for j in rig.joints]
    peak = np.zeros(len(rig.joints))
    for k in range(len(t)):
        for i, (qadr, dadr) in enumerate(columns):
            data.qpos[qadr], data.qvel[dadr], data.qacc[dadr] = q[k, i], velocity[k, i], acceleration[k, i]
        mujoco.mj_inverse(model, data)
        for i, (_, dadr) in enumerate(columns):
            friction = Motor(DRIVES[rig.joints[i].model.name], rig.load.friction).friction_nm
            peak[i] = max(peak[i], abs(data.qfrc_inverse[dadr]) + friction * (abs(velocity[k, i]) > 1e-3))
    return {j.name: float(v) for j, v in zip(rig.joints, peak, strict=True)}
