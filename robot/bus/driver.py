"""The bus driver on dynamixel-sdk: open, verify, configure, torque, sync write (limit-checked), sync read.

Every user-facing failure is a `BusError` naming the port or the servo. Known SDK bugs
(dynamixel-notes.md) are worked around: an outgoing packet whose params contain FF FF FD is sent with
proper byte stuffing by this module (the SDK would send it unstuffed), and Fast Bulk Read is never used.
"""

from __future__ import annotations

import errno
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

from ..dynamixel import protocol as wire
from ..dynamixel.control_table import (
    BUS_WATCHDOG,
    DRIVE_MODE,
    GOAL_POSITION,
    MAX_POSITION,
    MIN_POSITION,
    OPERATING_MODE,
    POSITION_MODE,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    RETURN_DELAY,
    TIME_BASED_PROFILE,
    TORQUE_ENABLE,
    VELOCITY_LIMIT,
    VELOCITY_UNIT_RPM,
)
from ..dynamixel.models import BY_NUMBER, degrees_to_ticks
from ..rig import Joint, Rig
from .errors import BusError, SafetyError
from .packets import CheckedPacketHandler, read_bytes
from .port import BlockingPort
from .reads import HEALTH, POSITION, STATE, Block, ServoState, health_of

SPEED_GUARD_MARGIN = 1.25  # the last write's guard allows this much over a joint's speed limit


@dataclass
class DynamixelBus:
    """One open port with a rig's servos on it."""

    port: PortHandler
    packets: PacketHandler
    rig: Rig
    tries: int = 3  # attempts per transaction (read, ping, register write) before a servo counts as silent
    bytes_written: int = 0  # instruction bytes sent by sync writes (for the bus load)
    last_goal: np.ndarray | None = None  # the Goal Position last written to every joint (ticks, rig order)
    speed_guarded_writes: int = 0  # goals held to a joint's speed limit by the guard in write_goals
    frame_s: float | None = None  # the per-frame profile's time (dense streaming), once configured
    _last_step: np.ndarray | None = None  # the last dense goal's step from the one before (ticks)
    _last_write_s: float | None = None  # when the last goal was written (monotonic s)

    # ---- opening --------------------------------------------------------------------------------
    @classmethod
    def open(cls, rig: Rig, port_name: str | None = None, port: PortHandler | None = None) -> DynamixelBus:
        """Open the rig's port (or `port_name`, or an already prepared PortHandler) at the rig's baud rate."""
        if port is None:
            port = open_port(port_name or rig.port, rig.baud)
        return cls(port, CheckedPacketHandler(), rig)

    def close(self) -> None:
        self.port.closePort()

    # ---- checks and configuration -------------------------------------------------------------------
    def verify(self) -> None:
        """Every joint's servo answers a ping with the model the rig names."""
        for joint in self.rig.joints:
            number, result, error = self.retried(self.packets.ping, joint.servo_id)
            if result != COMM_SUCCESS:
                raise BusError(f"servo {joint.servo_id} ({joint.name}) does not answer on {self.port.getPortName()} "
                               f"at {self.rig.baud} baud ({self.packets.getTxRxResult(result)})")
            if number != joint.model.model_number:
                found = BY_NUMBER[number].name if number in BY_NUMBER else f"model number {number}"
                raise BusError(f"servo {joint.servo_id} ({joint.name}) is a {found}, the rig says {joint.model.name}")

    def configure(self, profiled: bool) -> None:
        """Torque off, then Return Delay Time 0, position mode, the profile kind, limits and speed limit.
        Dense streaming (`profiled` False) gives every goal a time-based profile one control period long:
        the servo's own trajectory moves on evenly from frame to frame instead of jumping to each goal and
        waiting for the next (which made the shaft speed up and slow down within every frame)."""
        self.torque(False)
        frame_ms = 0 if profiled else max(1, round(1000.0 / self.rig.control_hz))
        self.frame_s = frame_ms / 1000.0 or None
        for joint in self.rig.joints:
            low, high = joint.tick_limits()
            velocity_limit = int(np.ceil(joint.max_velocity_dps / 6.0 / VELOCITY_UNIT_RPM))
            for address, size, value in ((RETURN_DELAY, 1, 0), (OPERATING_MODE, 1, POSITION_MODE),
                                         (DRIVE_MODE, 1, TIME_BASED_PROFILE),
                                         (MIN_POSITION, 4, low), (MAX_POSITION, 4, high),
                                         (VELOCITY_LIMIT, 4, velocity_limit),
                                         (PROFILE_ACCELERATION, 4, 0), (PROFILE_VELOCITY, 4, frame_ms)):
                self.write(joint, address, size, value)

    def write(self, joint: Joint, address: int, size: int, value: int) -> None:
        write = {1: self.packets.write1ByteTxRx, 2: self.packets.write2ByteTxRx, 4: self.packets.write4ByteTxRx}[size]
        result, error = self.retried(write, joint.servo_id, address, int(value))
        if result != COMM_SUCCESS or error & 0x7F:
            why = self.packets.getTxRxResult(result) if result != COMM_SUCCESS else self.packets.getRxPacketError(error)
            raise BusError(f"servo {joint.servo_id} ({joint.name}): writing {value} at address {address} "
                           f"failed ({why})")

    def retried(self, instruction: Callable[..., tuple], servo_id: int, *args: int) -> tuple:
        """One SDK TxRx instruction (ping, register write: safe to repeat) to `servo_id`, sent up to
        `tries` times while no status packet comes back (a lost or late reply); the SDK's result
        tuple, whose second-last item is the communication result."""
        for _ in range(self.tries):
            answer = instruction(self.port, servo_id, *args)
            if answer[-2] == COMM_SUCCESS:
                break
        return answer

    def read_block(self, joint: Joint, address: int, length: int) -> bytes | None:
        """`length` bytes from `address` of one joint's servo (checked reply, `tries` attempts), or None."""
        return read_bytes(self.packets, self.port, joint.servo_id, address, length, self.tries)

    def arm_watchdog(self, units_20ms: int) -> None:
        """Bus Watchdog on every servo (0 disarms): it stops a servo that hears nothing for that long."""
        self.sync_write_bytes(BUS_WATCHDOG, 1, [units_20ms] * len(self.rig.joints))
        if units_20ms and hasattr(self.port, "start_silence_watch"):
            self.port.start_silence_watch()

    @property
    def longest_silence_s(self) -> float:
        """The longest gap between two packets sent since the watchdog was armed (0 when unknown)."""
        return float(getattr(self.port, "longest_silence_s", 0.0))

    def torque(self, on: bool, joints: Sequence[Joint] | None = None) -> None:
        joints = list(joints or self.rig.joints)
        self.sync_write_bytes(TORQUE_ENABLE, 1, [int(on)] * len(joints), joints)

    def torque_off_confirmed(self, attempts: int = 3) -> None:
        """Torque off, then read it back from every servo (retrying): a stop is not done until it is."""
        for _ in range(attempts):
            self.torque(False)
            if not any(state.torque for state in self.servo_states().values()):
                return
        raise BusError("torque did not turn off on every servo: switch the power off")

    # ---- streaming ------------------------------------------------------------------------------------
    def write_goals(self, ticks: Sequence[int], joints: Sequence[Joint] | None = None,
                    profile: tuple[Sequence[int], Sequence[int]] | None = None, hold: bool = False) -> None:
        """Sync-write Goal Position (and, with `profile`, Profile Acceleration and Velocity first), every
        value checked against its joint's calibrated limits: a value outside them raises SafetyError and
        nothing is sent. The last guard: no goal asks a joint to move faster than its speed limit from the
        goal last written (`speed_guarded`); `hold`: these are where the servos stand (torque on holds
        them there), the guard's new reference."""
        joints = list(joints or self.rig.joints)
        for joint, tick in zip(joints, ticks, strict=True):
            low, high = joint.tick_limits()
            if not low <= int(tick) <= high:
                raise SafetyError(f"servo {joint.servo_id} ({joint.name}): goal {int(tick)} is outside its limits "
                                  f"{low}–{high}; nothing was written")
        ticks = [int(t) for t in ticks] if hold else self.speed_guarded(ticks, joints, profile)
        self._remember(ticks, joints, hold or profile is not None)
        if profile is None:
            self.sync_write_bytes(GOAL_POSITION, 4, ticks, joints)
        else:
            accel, velocity = profile
            rows = [list(int(a).to_bytes(4, "little")) + list(int(v).to_bytes(4, "little"))
                    + list(int(t).to_bytes(4, "little")) for a, v, t in zip(accel, velocity, ticks, strict=True)]
            self._sync_write_rows(PROFILE_ACCELERATION, 12, rows, joints)

    def speed_guarded(self, ticks: Sequence[int], joints: Sequence[Joint],
                      profile: tuple[Sequence[int], Sequence[int]] | None) -> list[int]:
        """`ticks`, each held to what its joint's speed limit allows from the goal last written in the
        time the servo is given to get there: its profile's move time, the per-frame profile's, or a
        control period (SPEED_GUARD_MARGIN over, for rounding and compensation). A dense goal written
        before the last one's per-frame profile has run out (the frame before was late) moves the servo on
        from where that profile is, not from its goal: the part still to go counts against the step."""
        if self.last_goal is None:
            return [int(t) for t in ticks]
        index = self._joint_index
        unfinished = np.zeros(len(self.rig.joints))
        if profile is None and self.frame_s and self._last_write_s is not None:
            left = max(0.0, 1.0 - (time.monotonic() - self._last_write_s) / self.frame_s)
            unfinished = self._last_step * left
        out = []
        for n, (joint, tick) in enumerate(zip(joints, ticks, strict=True)):
            move_s = profile[1][n] / 1000.0 if profile is not None else (self.frame_s or 1.0 / self.rig.control_hz)
            most = joint.max_velocity_dps * max(move_s, 1.0 / self.rig.control_hz) * SPEED_GUARD_MARGIN
            most_ticks = degrees_to_ticks(most) + 1
            k = index[joint.servo_id]
            here = float(self.last_goal[k] - unfinished[k])  # where the servo's own profile is now
            out.append(int(np.clip(int(tick), np.ceil(here - most_ticks), np.floor(here + most_ticks))))
        if out != [int(t) for t in ticks]:
            self.speed_guarded_writes += 1
        return out

    def _remember(self, ticks: Sequence[int], joints: Sequence[Joint], hold: bool = False) -> None:
        if self.last_goal is None:
            if len(joints) < len(self.rig.joints):
                return
            self.last_goal = np.zeros(len(self.rig.joints), dtype=np.int64)
            self._last_step = np.zeros(len(self.rig.joints))
        for joint, tick in zip(joints, ticks, strict=True):
            k = self._joint_index[joint.servo_id]
            self._last_step[k] = 0.0 if hold else int(tick) - int(self.last_goal[k])
            self.last_goal[k] = int(tick)
        self._last_write_s = time.monotonic()

    @functools.cached_property
    def _joint_index(self) -> dict[int, int]:
        """Servo ID → its joint's place in the rig's order."""
        return {j.servo_id: k for k, j in enumerate(self.rig.joints)}

    def sync_write_bytes(
        self, address: int, size: int, values: Sequence[int], joints: Sequence[Joint] | None = None
    ) -> None:
        joints = list(joints or self.rig.joints)
        rows = [list(int(v).to_bytes(size, "little", signed=int(v) < 0)) for v in values]
        self._sync_write_rows(address, size, rows, joints)

    def _sync_write_rows(self, address: int, size: int, rows: list[list[int]], joints: Sequence[Joint]) -> None:
        params = b"".join(bytes([j.servo_id]) + bytes(r) for j, r in zip(joints, rows, strict=True))
        self.bytes_written += 14 + len(params)
        if b"\xff\xff\xfd" in params:  # the SDK would send this unstuffed (its known bug): send it ourselves
            packet = wire.build_packet(wire.BROADCAST_ID, wire.SYNC_WRITE,
                                       address.to_bytes(2, "little") + size.to_bytes(2, "little") + params)
            self.port.clearPort()
            if self.port.writePort(list(packet)) != len(packet):
                raise BusError(f"{self.port.getPortName()}: sync write failed (port write)")
            return
        group = GroupSyncWrite(self.port, self.packets, address, size)
        for joint, row in zip(joints, rows, strict=True):
            group.addParam(joint.servo_id, row)
        result = group.txPacket()
        if result != COMM_SUCCESS:
            raise BusError(f"{self.port.getPortName()}: sync write failed ({self.packets.getTxRxResult(result)})")

    def read_items(self, address: int, size: int, joints: Sequence[Joint] | None = None,
                   signed: bool = False) -> dict[int, int]:
        """Sync-read one item from every joint's servo, retrying; raises BusError naming a silent servo.
        `signed` for items that can be negative (positions, velocities). (A show reads only the blocks
        of reads.py: an item here must not share its size with one of them, or a late reply could pass.)"""
        block = Block(f"address {address}", address, size)
        blocks = self.read_block_all(block, joints)
        return {sid: block.value(data, address, size, signed) for sid, data in blocks.items()}

    def read_block_all(self, block: Block, joints: Sequence[Joint] | None = None) -> dict[int, bytes]:
        """Sync-read one block from every joint's servo (ID → its bytes), retrying; raises BusError
        naming a silent servo."""
        joints = list(joints or self.rig.joints)
        group = GroupSyncRead(self.port, self.packets, block.address, block.length)
        for joint in joints:
            group.addParam(joint.servo_id)
        last = COMM_SUCCESS
        for _ in range(self.tries):
            last = group.txRxPacket()
            if last == COMM_SUCCESS and all(group.isAvailable(j.servo_id, block.address, block.length) for j in joints):
                return {j.servo_id: bytes(group.data_dict[j.servo_id]) for j in joints}
        # The SDK's group read takes the replies in order and stops at the first that fails: that servo is
        # the one to name. (Pinging each servo to find it took ~35 ms a silent servo, long enough for the
        # others' Bus Watchdog to trip while nothing was written.)
        silent = next((j for j in joints if not group.data_dict.get(j.servo_id)), joints[0])
        raise BusError(f"servo {silent.servo_id} ({silent.name}) stopped answering "
                       f"({self.packets.getTxRxResult(last)}, {self.tries} tries)")

    def present_ticks(self) -> np.ndarray:
        values = self.read_items(POSITION.address, POSITION.length, signed=True)
        return np.array([values[j.servo_id] for j in self.rig.joints])

    def servo_states(self) -> dict[int, ServoState]:
        """Every servo's torque state and Hardware Error Status (ID → ServoState), in one read."""
        return {sid: ServoState.of(data) for sid, data in self.read_block_all(STATE).items()}

    def hardware_errors(self) -> dict[int, int]:
        """Hardware Error Status of every servo that has one (ID → bits)."""
        return {sid: state.hardware_error for sid, state in self.servo_states().items() if state.hardware_error}

    def temperatures(self) -> dict[int, int]:
        """Present Temperature of every servo (ID → °C)."""
        return {sid: health_of(data)[1] for sid, data in self.read_block_all(HEALTH).items()}


def open_port(name: str, baud: int | None = None) -> PortHandler:
    """An open PortHandler (at `baud` when given); a failure is one BusError line saying how to fix it."""
    port = BlockingPort(name)
    try:
        opened = port.openPort() and (baud is None or port.setBaudRate(baud))
    except Exception as exc:  # pyserial raises SerialException (an OSError subclass, or wrapping one)
        raise BusError(explain_open_failure(name, exc)) from None
    if not opened:
        raise BusError(f"{name}: cannot open the port" + (f" at {baud} baud" if baud else ""))
    return port


def explain_open_failure(name: str, exc: Exception) -> str:
    code = getattr(exc, "errno", None) or getattr(getattr(exc, "__context__", None), "errno", None)
    text = str(exc)
    if code == errno.ENOENT or "No such file" in text or "could not open port" in text and "[Errno 2]" in text:
        return f"{name}: no such port (is the adapter plugged in? `ls /dev/ttyUSB* /dev/ttyACM*`)"
    if code == errno.EACCES or "Permission denied" in text:
        return (f"{name}: permission denied (add yourself to the dialout group: `sudo usermod -aG dialout $USER`, "
                "then log in again)")
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or "exclusively lock" in text:
        return (f"{name}: port busy: another program is using it (another midi-dancer, Dynamixel Wizard: "
                f"`fuser {name}`)")
    return f"{name}: cannot open the port ({text})"
