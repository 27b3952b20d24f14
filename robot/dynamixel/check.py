"""`check`: everything a performance relies on, servo by servo, with a verdict."""

from __future__ import annotations

from dataclasses import dataclass

from dynamixel_sdk import COMM_SUCCESS

from robot.dynamixel.driver import (
    HARDWARE_ERROR,
    MAX_POSITION,
    MIN_POSITION,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    DynamixelBus,
    describe_hardware_error,
)
from robot.dynamixel.models import BY_NUMBER

PRESENT_VOLTAGE, TEMPERATURE_LIMIT, MAX_VOLTAGE, MIN_VOLTAGE = 144, 31, 32, 34
WARM_MARGIN_C = 10  # a servo within this of its temperature limit is a warning


@dataclass(frozen=True)
class Finding:
    level: str  # "ok", "warning" or "fail"
    subject: str
    text: str


def check_rig(bus: DynamixelBus) -> list[Finding]:
    """Findings for the rig on an open bus; a performance needs no "fail"."""
    rig, out = bus.rig, []
    if rig.latency_ms <= 0:
        out.append(Finding("warning", rig.name, "latency_ms is 0: run `midi-dancer calibrate --latency` "
                                                "so commands reach the servos on the beat"))
    for joint in rig.joints:
        subject = f"servo {joint.servo_id} ({joint.name})"
        number, result, _ = bus.retried(bus.packets.ping, joint.servo_id)
        if result != COMM_SUCCESS:
            out.append(Finding("fail", subject, f"does not answer at {rig.baud} baud"))
            continue
        if number != joint.model.model_number:
            found = BY_NUMBER[number].name if number in BY_NUMBER else f"model number {number}"
            out.append(Finding("fail", subject, f"is a {found}, the rig says {joint.model.name}"))
            continue

        def read(address: int, size: int, joint=joint) -> int | None:
            reader = {1: bus.packets.read1ByteTxRx, 2: bus.packets.read2ByteTxRx, 4: bus.packets.read4ByteTxRx}[size]
            value, res, _ = reader(bus.port, joint.servo_id, address)
            return value if res == COMM_SUCCESS else None

        errors = read(HARDWARE_ERROR, 1)
        if errors:
            out.append(Finding("fail", subject, f"hardware error: {describe_hardware_error(errors)} (reboot it)"))
        low, high = joint.tick_limits()
        limits = (read(MIN_POSITION, 4), read(MAX_POSITION, 4))
        if limits != (low, high):
            out.append(Finding("warning", subject, f"position limits in the servo are {limits[0]}–{limits[1]}, "
                                                   f"the rig's {low}–{high} (perform writes them)"))
        position = read(PRESENT_POSITION, 4)
        if position is not None and not low <= position <= high:
            out.append(Finding("fail", subject, f"is at tick {position}, outside its limits {low}–{high}: "
                                                "move it inside by hand"))
        temperature, limit = read(PRESENT_TEMPERATURE, 1), read(TEMPERATURE_LIMIT, 1)
        if temperature is not None and limit is not None and temperature >= limit - WARM_MARGIN_C:
            out.append(Finding("warning", subject, f"is warm: {temperature} °C (limit {limit} °C)"))
        voltage, v_max, v_min = read(PRESENT_VOLTAGE, 2), read(MAX_VOLTAGE, 2), read(MIN_VOLTAGE, 2)
        if None not in (voltage, v_max, v_min) and not v_min <= voltage <= v_max:
            out.append(Finding("fail", subject, f"supply {voltage / 10:.1f} V is outside {v_min / 10:.1f}–"
                                                f"{v_max / 10:.1f} V"))
        if not any(f.subject == subject for f in out):
            out.append(Finding("ok", subject, f"{joint.model.name}, tick {position}, {temperature} °C, "
                                              f"{(voltage or 0) / 10:.1f} V"))
    return out
