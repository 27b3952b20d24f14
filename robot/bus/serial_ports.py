"""The machine's serial ports, for finding the servos' adapter (`midi-dancer ports --serial`, `--find`).

pyserial's `list_ports.comports()`: each port with its description and USB VID:PID. FTDI chips
(VID 0x0403) are what ROBOTIS's U2D2 (an FT232H, 0403:6014) and most Dynamixel adapters are built on, so
those are marked. `find_new_port` is the unplug-and-replug flow (as LeRobot's `lerobot-find-port` does):
the port that disappears when the adapter is unplugged is its port.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

FTDI_VID = 0x0403
U2D2_PID = 0x6014  # FT232H


@dataclass(frozen=True)
class SerialPort:
    device: str
    description: str
    vid: int | None
    pid: int | None

    @property
    def usb_id(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}" if self.vid is not None and self.pid is not None else "–"

    @property
    def kind(self) -> str:
        """What the port probably is, for a Dynamixel bus."""
        if self.vid == FTDI_VID and self.pid == U2D2_PID:
            return "U2D2 or another FT232H adapter"
        if self.vid == FTDI_VID:
            return "FTDI adapter"
        return "usb serial" if self.vid is not None else ""


def serial_ports() -> list[SerialPort]:
    """Every serial port the system lists, sorted by device name."""
    from serial.tools import list_ports

    return sorted((SerialPort(p.device, p.description or "", p.vid, p.pid) for p in list_ports.comports()),
                  key=lambda p: p.device)


def find_new_port(ask: Callable[[str], object], list_ports: Callable[[], list[SerialPort]] = serial_ports) -> str:
    """The adapter's port: the one that is gone after the user unplugs it (`ask` shows a prompt and waits).
    Raises LookupError when none, or more than one, went away."""
    before = {p.device for p in list_ports()}
    ask("Unplug the servos' USB adapter, then press Enter ")
    after = {p.device for p in list_ports()}
    gone = sorted(before - after)
    if len(gone) != 1:
        seen = ", ".join(gone) if gone else "no port"
        raise LookupError(f"{seen} went away when the adapter was unplugged: plug it in, run again, and unplug "
                          "only the adapter")
    ask(f"The adapter is {gone[0]}. Plug it back in, then press Enter ")
    return gone[0]
