"""The servo's inside for the physical twin: its DC motor and gearbox, and the firmware's position controller.

Motor (at the output shaft, after the gearbox): the torque–speed line of a DC motor,
    τ = τ_peak · (V / V_rated) · (PWM / 885) − τ_peak · ω / ω_free,
clipped by the Current Limit where the model has one (XM430, XL330), minus the gears' Coulomb friction
τ_f = friction · τ_stall (applied by the physics engine). The datasheet's figures are what the horn gives,
friction included, so the motor itself is stronger by it: τ_peak = τ_stall + τ_f and ω_free = ω_no_load ·
(1 + friction). What is left at the horn is the datasheet's line exactly: τ_stall at standstill, zero
torque at the no-load speed.
The rotor's inertia seen through the gearbox (`armature`) is not in the datasheets: it is set from a
mechanical time constant of `MECHANICAL_TIME_S` (8 ms, the order of small DC motors: an MX-28's Maxon
motor through its 193:1 gearbox gives 7.4 ms), J = τ_m · τ_stall / ω_free.

Controller (e-manual, "Position PID Gain, Feedforward 1st/2nd Gains"): PWM = KPP·e + KPI·Σe + KPD·Δe +
KFF1·v_d + KFF2·a_d, with KPP = P/128, KPI = I/65536, KPD = D/16, KFF = FF/4 (the table's values), e the
position error in ticks, v_d and a_d the profile's velocity (ticks per 1 ms period) and acceleration
(ticks per period²); the sum is clipped to the Goal PWM / PWM Limit (885 = 100 %). The integral is held
where it alone would saturate the output (the e-manual's anti-windup, whose gain is not published).
Units: N·m, rad/s, volts, amperes; positions in ticks where the firmware works in ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PWM_FULL = 885  # Goal PWM / PWM Limit units: 885 = 100 % duty
MECHANICAL_TIME_S = 0.008  # rotor + gearbox: the time constant of the unloaded motor's speed
DEFAULT_FRICTION = 0.08  # Coulomb friction of motor and gears, a fraction of the stall torque
CONTROL_PERIOD_S = 0.001  # the firmware's position loop


@dataclass(frozen=True)
class DriveSpec:
    """A model's motor and gearbox, from its e-manual specification table (at the rated voltage)."""

    stall_torque_nm: float
    stall_current_a: float
    no_load_rpm: float
    rated_v: float
    gear_ratio: float
    mass_kg: float
    current_unit_a: float | None  # Present Current / Current Limit unit; None: the model reports Present Load

    @property
    def no_load_rad_s(self) -> float:
        return self.no_load_rpm * 2 * math.pi / 60.0


DRIVES: dict[str, DriveSpec] = {
    "XL430-W250": DriveSpec(1.4, 1.3, 57.0, 11.1, 258.5, 0.0572, None),
    "XM430-W350": DriveSpec(4.1, 2.3, 46.0, 12.0, 353.5, 0.082, 0.00269),
    "XL330-M288": DriveSpec(0.52, 1.47, 103.0, 5.0, 288.4, 0.018, 0.001),
}


@dataclass(frozen=True)
class Motor:
    """One servo's motor as the twin drives it: torque from PWM duty, shaft speed and supply voltage."""

    drive: DriveSpec
    friction: float = DEFAULT_FRICTION

    @property
    def peak_torque_nm(self) -> float:
        """The motor's torque at standstill and full duty, before the gears' friction takes its share."""
        return self.drive.stall_torque_nm * (1.0 + self.friction)

    @property
    def free_speed_rad_s(self) -> float:
        return self.drive.no_load_rad_s * (1.0 + self.friction)

    @property
    def back_emf_nm_s(self) -> float:
        """N·m per rad/s the motor loses to its back-EMF (at any voltage)."""
        return self.peak_torque_nm / self.free_speed_rad_s

    @property
    def friction_nm(self) -> float:
        return self.friction * self.drive.stall_torque_nm

    @property
    def torque_per_amp(self) -> float:
        """N·m of motor torque per ampere (the stall current gives the peak torque)."""
        return self.peak_torque_nm / self.drive.stall_current_a

    @property
    def armature_kg_m2(self) -> float:
        """The rotor's inertia seen at the output shaft."""
        return MECHANICAL_TIME_S * self.peak_torque_nm / self.free_speed_rad_s

    def torque_nm(self, pwm: float, speed_rad_s: float, volts: float, current_limit_a: float | None) -> float:
        """Motor torque at the output (before friction) for a PWM value (−885…885), the shaft's speed and
        the supply voltage, within the Current Limit (amperes, None: no limit)."""
        torque = (self.peak_torque_nm * (volts / self.drive.rated_v) * (pwm / PWM_FULL)
                  - self.back_emf_nm_s * speed_rad_s)
        if current_limit_a is not None:
            limit = current_limit_a * self.torque_per_amp
            torque = max(-limit, min(limit, torque))
        return torque


@dataclass
class PositionController:
    """The firmware's position PID with feed-forward, one step per `CONTROL_PERIOD_S`; works in ticks."""

    integral: float = 0.0
    last_error: float | None = None

    def reset(self) -> None:
        self.integral, self.last_error = 0.0, None

    def pwm(self, gains: tuple[int, int, int, int, int], error_ticks: float, velocity_ticks: float,
            acceleration_ticks: float, pwm_limit: float) -> float:
        """PWM output for this period. `gains`: the table's (P, I, D, FF1, FF2); velocity in ticks per period,
        acceleration in ticks per period²."""
        p_gain, i_gain, d_gain, ff1, ff2 = gains
        kp, ki, kd = p_gain / 128.0, i_gain / 65536.0, d_gain / 16.0
        change = 0.0 if self.last_error is None else error_ticks - self.last_error
        self.last_error = error_ticks
        if ki > 0:
            self.integral += error_ticks
            bound = pwm_limit / ki  # anti-windup: the integral alone never asks for more than the limit
            self.integral = max(-bound, min(bound, self.integral))
        else:
            self.integral = 0.0
        out = (kp * error_ticks + ki * self.integral + kd * change
               + ff1 / 4.0 * velocity_ticks + ff2 / 4.0 * acceleration_ticks)
        return max(-pwm_limit, min(pwm_limit, out))
