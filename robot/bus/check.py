"""`check`: everything a performance relies on, servo by servo, with a verdict."""

from __future__ import annotations

from dataclasses import dataclass

from dynamixel_sdk import COMM_SUCCESS

from ..dynamixel.control_table import (
    HARDWARE_ERROR,
    MAX_POSITION,
    MAX_VOLTAGE,
    MIN_POSITION,
    MIN_VOLTAGE,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    PRESENT_VOLTAGE,
    TEMPERATURE_LIMIT,
    describe_hardware_error,
)
from ..dynamixel.models import BY_NUMBER
from .driver import DynamixelBus

WARM_MARGIN_C = 10  # a servo within this of its temperature limit is a warning
ITEMS = {"temperature_limit": (TEMPERATURE_LIMIT, 1), "max_voltage": (MAX_VOLTAGE, 2), "min_voltage": (MIN_VOLTAGE, 2),
         "max_position": (MAX_POSITION, 4), "min_position": (MIN_POSITION, 4),
         "hardware_error": (HARDWARE_ERROR, 1), "position": (PRESENT_POSITION, 4), "voltage": (PRESENT_VOLTAGE, 2),
         "temperature": (PRESENT_TEMPERATURE, 1)}  # what check reads of each servo: address, size
# ... read as two blocks of different lengths (EEPROM 31–55, RAM 70–146): a late reply to one can never be
# taken for the other, as one item's could for another item of the same size.
EEPROM_BLOCK = (TEMPERATURE_LIMIT, MIN_POSITION + 4 - TEMPERATURE_LIMIT)
RAM_BLOCK = (HARDWARE_ERROR, PRESENT_TEMPERATURE + 1 - HARDWARE_ERROR)
BLOCKS = (EEPROM_BLOCK, RAM_BLOCK)


def read_items_of(bus: DynamixelBus, joint) -> tuple[dict[str, int], list[str]]:
    """Every ITEMS value of one joint's servo, and the names of the items that could not be read."""
    values: dict[str, int] = {}
    unreadable: list[str] = []
    for start, length in BLOCKS:
        block = bus.read_block(joint, start, length)
        inside = [name for name, (address, _) in ITEMS.items() if start <= address < start + length]
        if block is None:
            unreadable += [name.replace("_", " ") for name in inside]
        else:
            values.update(decode_block(block, start, inside))
    return values, unreadable


def decode_block(block: bytes, start: int, names: list[str]) -> dict[str, int]:
    """The named ITEMS out of a block of the control table read from address `start`."""
    return {name: int.from_bytes(block[ITEMS[name][0] - start : ITEMS[name][0] - start + ITEMS[name][1]], "little",
                                 signed=name == "position") for name in names}


@dataclass(frozen=True)
class Finding:
    level: str  # "ok", "warning" or "fail"
    subject: str
    text: str

    def as_dict(self) -> dict:
        return {"level": self.level, "subject": self.subject, "text": self.text}


def check_rig(bus: DynamixelBus) -> list[Finding]:
    """Findings for the rig on an open bus; a performance needs no "fail"."""
    rig, out = bus.rig, []
    if rig.latency_ms <= 0:
        out.append(Finding("warning", rig.name, "latency_ms is 0: " + latency_advice(rig)))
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

        values, unreadable = read_items_of(bus, joint)
        if unreadable:
            out.append(Finding("fail", subject, f"cannot read {', '.join(unreadable)} (no valid reply in "
                                                f"{bus.tries} tries)"))
            continue
        errors, position = values["hardware_error"], values["position"]
        if errors:
            out.append(Finding("fail", subject, f"hardware error: {describe_hardware_error(errors)} (reboot it)"))
        low, high = joint.tick_limits()
        limits = (values["min_position"], values["max_position"])
        written = "" if limits == (low, high) else (f"; its limits {limits[0]}–{limits[1]} become the rig's "
                                                    f"{low}–{high} as a show starts")
        if not low <= position <= high:
            out.append(Finding("fail", subject, f"is at tick {position}, outside its limits {low}–{high}: "
                                                "move it inside by hand"))
        temperature, limit = values["temperature"], values["temperature_limit"]
        if temperature >= limit - WARM_MARGIN_C:
            out.append(Finding("warning", subject, f"is warm: {temperature} °C (limit {limit} °C)"))
        voltage, v_max, v_min = values["voltage"], values["max_voltage"], values["min_voltage"]
        if not v_min <= voltage <= v_max:
            out.append(Finding("fail", subject, f"supply {voltage / 10:.1f} V is outside {v_min / 10:.1f}–"
                                                f"{v_max / 10:.1f} V"))
        if not any(f.subject == subject for f in out):
            out.append(Finding("ok", subject, f"{joint.model.name}, tick {position}, {temperature} °C, "
                                              f"{voltage / 10:.1f} V{written}"))
    return out


def latency_advice(rig) -> str:
    """What to run so that the rig's commands reach the servos on the beat."""
    return calibrate_advice(rig) + " so commands reach the servos on the beat"


def calibrate_advice(rig) -> str:
    """The `calibrate --latency` to run for the rig (a default rig is copied first: calibrate never writes
    one)."""
    from pathlib import Path

    from ..rig.rig_file import is_default_rig

    if is_default_rig(Path(rig.source)):
        return (f"a default rig: copy it (`cp {rig.source} my-rig.toml`), then run `midi-dancer calibrate "
                "--latency --rig my-rig.toml`")
    return f"run `midi-dancer calibrate --latency --rig {rig.source}`"
