"""Servo models the project supports, with the figures the rig and the simulator need.

Sources: the ROBOTIS e-manual X-series pages (model numbers, resolution, Velocity Limit defaults) and
the models' datasheets (no-load speeds at the rated voltage). Position mode covers one turn: ticks 0–4095, 0.088°/tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TICKS_PER_REV = 4096
TICKS_PER_DEGREE = TICKS_PER_REV / 360.0
TICKS_PER_RADIAN = TICKS_PER_REV / (2 * math.pi)


def degrees_to_ticks(degrees):
    """Degrees (a number or an array) as position ticks (not rounded, no zero offset)."""
    return degrees * TICKS_PER_DEGREE


def ticks_to_degrees(ticks):
    """Position ticks (a number or an array; no zero offset) as degrees."""
    return ticks / TICKS_PER_DEGREE


def radians_to_ticks(radians):
    """Radians (a number or an array) as position ticks (not rounded, no zero offset)."""
    return radians * TICKS_PER_RADIAN


def ticks_to_radians(ticks):
    """Position ticks (a number or an array; no zero offset) as radians."""
    return ticks / TICKS_PER_RADIAN


@dataclass(frozen=True)
class ServoModel:
    """One Dynamixel model: identity, resolution and speed."""

    name: str
    model_number: int
    no_load_rpm: float  # at the rated voltage
    rated_voltage: float
    velocity_limit_default: int  # register 44, 0.229 rpm units
    temperature_limit_c: int
    tick_min: int = 0
    tick_max: int = TICKS_PER_REV - 1

    @property
    def no_load_dps(self) -> float:
        """No-load speed in degrees per second: the hard physical limit of the output shaft."""
        return self.no_load_rpm * 6.0

    @property
    def no_load_ticks_per_s(self) -> float:
        return self.no_load_rpm * TICKS_PER_REV / 60.0


MODELS: dict[str, ServoModel] = {
    m.name: m
    for m in (
        ServoModel("XL430-W250", 1060, 57.0, 11.1, 265, 72),
        ServoModel("XM430-W350", 1020, 46.0, 12.0, 200, 80),
        ServoModel("XL330-M288", 1200, 103.0, 5.0, 445, 70),
    )
}
BY_NUMBER: dict[int, ServoModel] = {m.model_number: m for m in MODELS.values()}
