"""Finding servos on a bus: every baud rate asked in turn, a broadcast ping, then each servo's state."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from dynamixel_sdk import COMM_SUCCESS

from ..dynamixel.control_table import FACTORY_BAUD, PORT_BAUDS, describe_hardware_error
from ..dynamixel.models import BY_NUMBER
from .check import RAM_BLOCK, decode_block
from .driver import BusError, open_port
from .packets import CheckedPacketHandler, read_bytes

_LIKELIEST = (FACTORY_BAUD, 1_000_000)  # a new servo's, and the usual performing rate
ALL_BAUDS = (*_LIKELIEST, *(b for b in PORT_BAUDS if b not in _LIKELIEST and b != min(PORT_BAUDS)), min(PORT_BAUDS))


@dataclass(frozen=True)
class FoundServo:
    servo_id: int
    model: str
    firmware: int
    baud: int
    position_ticks: int | None
    voltage_v: float | None
    temperature_c: int | None
    errors: str

    def as_dict(self) -> dict:
        return asdict(self)


def scan(port_name: str, bauds: tuple[int, ...] = ALL_BAUDS) -> list[FoundServo]:
    """Every servo that answers on the port at any of the baud rates (sorted by baud, then ID)."""
    port, packets = open_port(port_name), CheckedPacketHandler()
    found: list[FoundServo] = []
    try:
        for baud in bauds:
            if not port.setBaudRate(baud):
                raise BusError(f"{port_name}: cannot set {baud} baud")
            answers, result = packets.broadcastPing(port)
            if result != COMM_SUCCESS:
                continue
            for servo_id in sorted(answers):
                model_number, firmware = answers[servo_id]
                found.append(_state(port, packets, servo_id, model_number, firmware, baud))
    finally:
        port.closePort()
    return found


def _state(port, packets, servo_id: int, model_number: int, firmware: int, baud: int) -> FoundServo:
    """What a found servo reports, from one read of its RAM block (checked, retried)."""
    start, length = RAM_BLOCK
    block = read_bytes(packets, port, servo_id, start, length)
    names = ["position", "voltage", "hardware_error", "temperature"]
    values: dict = decode_block(block, start, names) if block is not None else dict.fromkeys(names)
    errors = values["hardware_error"]
    model = BY_NUMBER[model_number].name if model_number in BY_NUMBER else f"model {model_number}"
    state = describe_hardware_error(errors) if errors else ("" if errors == 0 else "unreadable")
    voltage = values["voltage"]
    return FoundServo(servo_id, model, firmware, baud, values["position"], None if voltage is None else voltage / 10,
                      values["temperature"], state)
