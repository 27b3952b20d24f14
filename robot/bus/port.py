"""The serial port under the driver: opened exclusively, waiting for replies in the kernel, and a lost
link reported as one `LinkLost` error.

The SDK's `PortHandler` opens the port with `timeout=0` and its packet loop calls `readPort` again and
again until the reply is whole or the packet timeout passes: a busy wait of ~2 ms CPU per bus cycle.
On a loaded 2-core machine that spinning controller starves whatever has to answer it — the simulator
in its own process, or the USB stack — and reads time out that would have succeeded. `BlockingPort`
keeps the SDK's timeouts exactly (same deadline per packet) but sleeps in `select()` until a byte
arrives or the deadline passes, so a cycle costs almost no CPU.

It also opens the device exclusively, two ways: pyserial's `exclusive=True` (an advisory `flock`: a
second midi-dancer on the same bus is refused, "port busy") and the terminal's own TIOCEXCL, which the
kernel enforces on every later open(2) — a plain SDK PortHandler, Dynamixel Wizard, `screen` — except
by root (CAP_SYS_ADMIN). Neither program's goals can then interleave with the show's.
A port that vanishes mid-song (adapter unplugged, simulator gone) raises `LinkLost`, a `BusError`, which
the performance loop turns into a safety stop.

On a pty served by midi-dancer's simulator (it keeps a heartbeat: `robot.dynamixel.heartbeat`), a packet's
deadline is moved on by the time the simulator itself did not run meanwhile (at most
`MAX_EXCUSED_STARVATION_S` a packet): a simulator starved of CPU on a busy machine is not a silent servo.
A real adapter has no heartbeat: its timeouts are the SDK's, exactly.
"""

from __future__ import annotations

import array
import contextlib
import fcntl
import select
import termios
import time

import serial
from dynamixel_sdk import PortHandler

from ..dynamixel.heartbeat import HeartbeatReader
from .errors import LinkLost

TIOCGEXCL = 0x80045440  # Linux ≥ 3.8: is TIOCEXCL set (the termios module does not name it)
MAX_EXCUSED_STARVATION_S = 2.0  # a simulator starved longer than this a packet: the read fails as usual


class BlockingPort(PortHandler):
    """A dynamixel-sdk PortHandler: exclusive open, blocking waits bounded by the SDK's packet timeout,
    link failures as `LinkLost` (a BusError). `starvation_excused_s`: the time added to deadlines
    because the simulator behind the port did not run (0 on real hardware)."""

    simulator: HeartbeatReader | None = None
    starvation_excused_s = 0.0
    longest_silence_s = 0.0  # the longest time between two packets sent, since `start_silence_watch`
    _last_write: float | None = None
    _starved_at_start = 0.0
    _excused_this_packet = 0.0

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - the SDK's name
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS,
                                 timeout=0, exclusive=True)
        with contextlib.suppress(OSError, AttributeError):  # (not a terminal: an in-process test port)
            fcntl.ioctl(self.ser.fileno(), termios.TIOCEXCL)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        self.simulator = HeartbeatReader.find(self.port_name)
        return True

    def setPacketTimeout(self, packet_length) -> None:  # noqa: N802
        super().setPacketTimeout(packet_length)
        self._start_starvation_clock()

    def setPacketTimeoutMillis(self, msec) -> None:  # noqa: N802
        super().setPacketTimeoutMillis(msec)
        self._start_starvation_clock()

    def _start_starvation_clock(self) -> None:
        if self.simulator is not None:
            self._starved_at_start, self._excused_this_packet = self.simulator.starved_s(), 0.0

    def isPacketTimeout(self) -> bool:  # noqa: N802
        """The SDK's deadline, moved on by the time the simulator did not run since the packet went out."""
        if self.getTimeSinceStart() <= self.packet_timeout:
            return False
        if self.simulator is not None:
            starved = min(self.simulator.starved_s() - self._starved_at_start, MAX_EXCUSED_STARVATION_S)
            extra = starved - self._excused_this_packet
            if extra > 0:
                self._excused_this_packet = starved
                self.starvation_excused_s += extra
                self.packet_timeout += 1000.0 * extra
                return False
        self.packet_timeout = 0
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

    def held_exclusively(self) -> bool:
        """The terminal refuses other opens (TIOCEXCL, read back with TIOCGEXCL on Linux; elsewhere: it was
        asked for)."""
        try:
            flag = array.array("i", [0])
            fcntl.ioctl(self.ser.fileno(), TIOCGEXCL, flag)
            return bool(flag[0])
        except OSError:
            return hasattr(termios, "TIOCEXCL")

    def start_silence_watch(self) -> None:
        """From now on, `longest_silence_s` is the longest gap between two packets (what a Bus Watchdog
        armed now would measure, at the controller's end)."""
        self._last_write, self.longest_silence_s = time.monotonic(), 0.0

    def writePort(self, packet) -> int:  # noqa: N802
        if self._last_write is not None:
            now = time.monotonic()
            self.longest_silence_s = max(self.longest_silence_s, now - self._last_write)
            self._last_write = now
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
        if self.simulator is not None:
            self.simulator.close()
            self.simulator = None
        with contextlib.suppress(serial.SerialException, OSError, termios.error):  # a port that is gone is closed
            self.ser.close()
        self.is_open = False

    def _lost(self, what: str, exc: Exception) -> LinkLost:
        self.is_using = False  # the SDK's transaction never ends; later calls must not report "port busy"
        return LinkLost(f"{self.port_name}: the link to the servos was lost ({what} failed: {exc})")
