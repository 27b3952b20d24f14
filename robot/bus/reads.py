"""What a show reads of every servo, each as one block of the control table with a length of its own.

A Protocol 2.0 status packet carries the servo's ID, an error byte and its data — not the address it
was read from. A reply that comes late (a busy machine, a slow adapter) is the first packet the next
request sees, and two items of the same size cannot be told apart: a late Bus Watchdog reply (10 =
0x0A) read as Hardware Error Status is "motor encoder error", a false emergency stop. So every read a
show makes has a length no other reply has — and the packet handler (packets.py) takes only a reply of
the length its own request asks for (a write's and a ping's replies have theirs too): a late reply is
skipped, never read as another item. (`check` and `scan` read blocks of other lengths again.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from ..dynamixel.control_table import (
    BUS_WATCHDOG,
    HARDWARE_ERROR,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    PRESENT_VOLTAGE,
    TORQUE_ENABLE,
    to_signed,
)


@dataclass(frozen=True)
class Block:
    """`length` bytes of the control table from `address`."""

    name: str
    address: int
    length: int

    def value(self, data: bytes, address: int, size: int, signed: bool = False) -> int:
        """The item of `size` bytes at `address` out of this block's `data`."""
        raw = int.from_bytes(data[address - self.address : address - self.address + size], "little")
        return to_signed(raw, size) if signed else raw


POSITION: Final = Block("present position", PRESENT_POSITION, 4)
WATCHDOG: Final = Block("bus watchdog", BUS_WATCHDOG, 1)
STATE: Final = Block("torque and hardware error", TORQUE_ENABLE, HARDWARE_ERROR + 1 - TORQUE_ENABLE)  # 64–70
HEALTH: Final = Block("voltage and temperature", PRESENT_VOLTAGE - 8, PRESENT_TEMPERATURE + 1 - (PRESENT_VOLTAGE - 8))
SHOW_READS: Final = (POSITION, WATCHDOG, STATE, HEALTH)

PING_REPLY_BYTES: Final = 3  # model number (2) and firmware version (1)
WRITE_REPLY_BYTES: Final = 0


def reply_lengths_are_distinct() -> bool:
    """No two of the show's reads, a ping and a write get replies of the same length."""
    lengths = [b.length for b in SHOW_READS] + [PING_REPLY_BYTES, WRITE_REPLY_BYTES]
    return len(set(lengths)) == len(lengths)


assert reply_lengths_are_distinct(), "two of the show's reads would get replies of one length"


@dataclass(frozen=True)
class ServoState:
    """One servo's torque state and Hardware Error Status bits (read together: the STATE block)."""

    torque: bool
    hardware_error: int

    @classmethod
    def of(cls, data: bytes) -> ServoState:
        return cls(bool(STATE.value(data, TORQUE_ENABLE, 1)), STATE.value(data, HARDWARE_ERROR, 1))


def health_of(data: bytes) -> tuple[float, int]:
    """(supply volts, temperature °C) out of a HEALTH block."""
    return HEALTH.value(data, PRESENT_VOLTAGE, 2) / 10.0, HEALTH.value(data, PRESENT_TEMPERATURE, 1)
