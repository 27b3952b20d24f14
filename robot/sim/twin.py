"""The physical twin: the rig's links with mass and inertia under gravity, driven by its servos' motors (MuJoCo).

The model is the rig's MJCF (robot/rig/rig_model.py: links, masses, joints with rotor inertia and friction).
`PhysicalTwin` steps that model in lock-step with the simulated servos: every 1 ms the servos' firmware
computes a PWM (robot/dynamixel/motor.py), the twin turns it into motor torque from the shaft's present speed,
integrates `SUBSTEPS` physics steps, and writes the true shaft angle, speed and torque back into each servo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..dynamixel.models import TICKS_PER_REV
from ..dynamixel.motor import DRIVES, Motor
from ..rig import Joint, Rig
from ..rig.rig_model import PhysicsError, require_physics, rig_mjcf
from .servo import STEP_S, SimServo
from .variant import TwinVariant

SUBSTEPS = 2  # physics steps per 1 ms firmware period
RADS_PER_TICK = 2 * math.pi / TICKS_PER_REV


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

    def __init__(self, rig: Rig, servos: dict[int, SimServo], variant: TwinVariant | None = None) -> None:
        """`variant`: a robot that differs from the rig file (robot/sim/variant.py); None: the file's own."""
        mujoco = require_physics()
        self.variant = variant
        file_rig, rig = rig, variant.rig(rig) if variant is not None else rig
        self._mj = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_string(rig_mjcf(rig, STEP_S / SUBSTEPS))
        except ValueError as exc:
            raise PhysicsError(f"{rig.source}: MuJoCo refused the rig's model: {exc}") from None
        self.data = mujoco.MjData(self.model)
        self.drives: list[_Drive] = []
        for joint in rig.joints:
            model_joint = self.model.joint(joint.name)
            servo = servos[joint.servo_id]
            spec = variant.drive(file_rig, joint) if variant is not None else DRIVES[joint.model.name]
            drive = _Drive(servo, joint, int(model_joint.qposadr[0]), int(model_joint.dofadr[0]),
                           Motor(spec, rig.load.friction))
            self.drives.append(drive)
            servo.motor_model = drive.motor
            self.data.qpos[drive.qpos] = float(joint.from_ticks(servo.motor))
        mujoco.mj_forward(self.model, self.data)

    def place(self, servo_id: int, ticks: float) -> None:
        """Put a servo's shaft at `ticks`, at rest (a start pose; the servo's own state is the caller's)."""
        drive = next(d for d in self.drives if d.joint.servo_id == servo_id)
        self.data.qpos[drive.qpos], self.data.qvel[drive.dof] = float(drive.joint.from_ticks(ticks)), 0.0
        self._mj.mj_forward(self.model, self.data)

    def step(self) -> None:
        """One firmware period: each servo's PWM → motor torque → `SUBSTEPS` physics steps → the servos' shafts."""
        data, qvel, force = self.data, self.data.qvel, self.data.qfrc_applied
        for drive in self.drives:
            if drive.servo.hand_position is not None:  # torque off, someone holds the joint: it goes where moved
                data.qpos[drive.qpos] = float(drive.joint.from_ticks(drive.servo.hand_position))
                qvel[drive.dof] = 0.0
        # What the firmware set for this period (PWM, supply, Current Limit; None: the inverter is off).
        inputs = [(d.servo.drive_pwm, d.servo.supply_volts(), d.servo.current_limit_a()) if d.servo.torque else None
                  for d in self.drives]
        torques = [0.0] * len(self.drives)
        for _ in range(SUBSTEPS):
            for k, drive in enumerate(self.drives):
                direction = drive.joint.direction
                if inputs[k] is not None:  # else the shaft is free but for friction
                    pwm, volts, limit = inputs[k]
                    torques[k] = drive.motor.torque_nm(pwm, qvel[drive.dof] * direction, volts, limit)
                force[drive.dof] = torques[k] * direction
            self._mj.mj_step(self.model, data)
        for k, drive in enumerate(self.drives):
            direction, joint = drive.joint.direction, drive.joint
            ticks = joint.zero_tick + direction * data.qpos[drive.qpos] / RADS_PER_TICK
            drive.servo.moved_by_physics(float(ticks), float(direction * qvel[drive.dof] / RADS_PER_TICK), torques[k],
                                         STEP_S)

    def gravity_torques_nm(self) -> dict[str, float]:
        """Each joint's gravity torque in the present pose (N·m, in the joint's sense)."""
        return {d.joint.name: float(self.data.qfrc_bias[d.dof]) for d in self.drives}

