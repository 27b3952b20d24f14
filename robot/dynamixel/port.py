"""The serial port under the driver: opened exclusively, waiting for replies in the kernel, and a lost
link reported as one `LinkLost` error.

The SDK's `PortHandler` opens the port with `timeout=0` and its packet loop calls `readPort` again and
again until the reply is whole or the packet timeout passes: a busy wait of ~2 ms CPU per bus cycle.
On a loaded 2-core machine that spinning controller starves whatever has to answer it — the simulator
in its own process, or the USB stack — and reads time out that would have succeeded. `BlockingPort`
keeps the SDK's timeouts exactly (same deadline per packet) but sleeps in `select()` until a byte
arrives or the deadline passes, so a cycle costs almost no CPU.

It also opens the device with an exclusive lock (pyserial's `exclusive=True`: `flock`): a second
midi-dancer on the same bus is refused ("port busy") instead of interleaving its goals with the first's.
A port that vanishes mid-song (adapter unplugged, simulator gone) raises `LinkLost`, a `BusError`, which
the performance loop turns into a safety stop.
"""

from __future__ import annotations

import contextlib
import select
import termios

import serial
from dynamixel_sdk import PortHandler

from robot.dynamixel.errors import LinkLost


class BlockingPort(PortHandler):
    """A dynamixel-sdk PortHandler: exclusive open, blocking waits bounded by the SDK's packet timeout,
    link failures as `LinkLost` (a BusError)."""

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - the SDK's name
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS,
                                 timeout=0, exclusive=True)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def readPort(self, length: int) -> bytes:  # noqa: N802
        """Up to `length` bytes: what is there, or else what arrives before the packet's deadline."""
        try:
            data = self.ser.read(length)
            if len(data) < length:
                remaining_s = (self.packet_timeout - self.getTimeSinceStart()) / 1000.0
                if remaining_s > 0 and select.select([self.ser.fileno()], [], [], remaining_s)[0]:
                    data += self.ser.read(length - len(data))
            return data
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._lost("read", exc) from None

    def writePort(self, packet) -> int:  # noqa: N802
        try:
            return self.ser.write(packet)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._lost("write", exc) from None

    def clearPort(self) -> None:  # noqa: N802
        try:
            self.ser.reset_input_buffer()
        except (serial.SerialException, OSError, termios.error, ValueError) as exc:
            raise self._lost("flush", exc) from None

    def closePort(self) -> None:  # noqa: N802
        with contextlib.suppress(serial.SerialException, OSError, termios.error):  # a port that is gone is closed
            self.ser.close()
        self.is_open = False

    def _lost(self, what: str, exc: Exception) -> LinkLost:
        self.is_using = False  # the SDK's transaction never ends; later calls must not report "port busy"
        return LinkLost(f"{self.port_name}: the link to the servos was lost ({what} failed: {exc})")
