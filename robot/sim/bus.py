"""The servo side of a Protocol 2.0 bus: decode instruction packets, let each servo answer.

`SimServos.handle(packet, now_s)` advances every servo to `now_s`, applies the instruction and returns the
status packets in the order the servos send them (each with the sender, so the transport can add its
Return Delay Time). Broadcast: only Ping, Sync Read, Fast Sync Read, Bulk Read and Fast Bulk Read get
replies; Status Return Level 0 answers only Ping, 1 answers Ping and reads, 2 everything.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..dynamixel import protocol as p
from .servo import SimServo


@dataclass(frozen=True)
class Reply:
    servo: SimServo | None
    data: bytes


@dataclass
class SimServos:
    """The servos on one bus, answering the instructions addressed to them (no wire: SimulatedBus times
    the bytes)."""

    servos: dict[int, SimServo] = field(default_factory=dict)
    deaf: set[int] = field(default_factory=set)  # IDs that do not hear the controller (fault, other baud)

    def add(self, servo: SimServo) -> None:
        if servo.servo_id in self.servos:
            raise ValueError(f"two simulated servos with ID {servo.servo_id}")
        self.servos[servo.servo_id] = servo

    def advance(self, now_s: float) -> None:
        for servo in self.servos.values():
            servo.advance(now_s)

    def _rekey(self) -> None:
        self.servos = {s.servo_id: s for s in self.servos.values()}

    def handle(self, packet: p.Packet, now_s: float) -> list[Reply]:
        self.advance(now_s)
        target = packet.servo_id
        if not packet.crc_ok:
            servo = self._get(target)
            return [self._status(servo, p.CRC_ERROR, read=False)] if servo and target != p.BROADCAST_ID else []
        for servo in self._addressed(packet):
            servo.heard()
        handler = _HANDLERS.get(packet.instruction)
        if handler is None:
            servo = self._get(target)
            return [self._status(servo, p.INSTRUCTION_ERROR, read=False)] if servo else []
        replies = handler(self, packet)
        self._rekey()
        return [r for r in replies if r is not None]

    def _get(self, servo_id: int) -> SimServo | None:
        return None if servo_id in self.deaf else self.servos.get(servo_id)

    def _addressed(self, packet: p.Packet) -> list[SimServo]:
        if packet.servo_id == p.BROADCAST_ID:
            return [s for sid, s in self.servos.items() if sid not in self.deaf]
        servo = self._get(packet.servo_id)
        return [servo] if servo else []

    @staticmethod
    def _status(servo: SimServo | None, error: int, params: bytes = b"", read: bool = False,
                ping: bool = False, reply_id: int | None = None, level: int | None = None) -> Reply | None:
        """A status packet, unless the servo's Status Return Level withholds it."""
        if servo is None:
            return None
        level = servo.get("status_return_level") if level is None else level
        if not ping and (level == 0 or (level == 1 and not read)):
            return None
        sender = servo.servo_id if reply_id is None else reply_id
        return Reply(servo, p.status_packet(sender, servo.status_error(error), params))

    # ---- instructions ---------------------------------------------------------------------------
    def _ping(self, packet: p.Packet) -> list[Reply | None]:
        def answer(servo: SimServo) -> Reply | None:
            info = servo.get("model_number").to_bytes(2, "little") + bytes([servo.get("firmware_version")])
            return self._status(servo, 0, info, ping=True)

        return [answer(s) for s in sorted(self._addressed(packet), key=lambda s: s.servo_id)]

    def _read(self, packet: p.Packet) -> list[Reply | None]:
        servo = self._get(packet.servo_id)
        if servo is None or len(packet.params) != 4:
            return [self._status(servo, p.DATA_LENGTH, read=True)] if servo else []
        address, length = _word(packet.params, 0), _word(packet.params, 2)
        error, data = servo.read(address, length)
        return [self._status(servo, error, data, read=True)]

    def _write(self, packet: p.Packet) -> list[Reply | None]:
        if len(packet.params) < 3:
            if packet.servo_id == p.BROADCAST_ID:
                return []
            return [self._status(s, p.DATA_LENGTH) for s in self._addressed(packet)]
        address, data = _word(packet.params, 0), packet.params[2:]
        replies = []
        for servo in self._addressed(packet):
            # A new ID or Status Return Level takes effect after this reply.
            addressed_as, level = servo.servo_id, servo.get("status_return_level")
            error = servo.write(address, data)
            if packet.servo_id != p.BROADCAST_ID:
                replies.append(self._status(servo, error, reply_id=addressed_as, level=level))
        return replies

    def _each(self, packet: p.Packet, apply) -> list[Reply | None]:
        """Apply `apply(servo) -> error` to every addressed servo; status replies unless broadcast."""
        replies = []
        for servo in self._addressed(packet):
            error = apply(servo)
            if packet.servo_id != p.BROADCAST_ID:
                replies.append(self._status(servo, error))
        return replies

    def _reg_write(self, packet: p.Packet) -> list[Reply | None]:
        address, data = _word(packet.params, 0), bytes(packet.params[2:])

        def register(servo: SimServo) -> int:
            error = servo.check_write(address, data)
            if not error:
                servo.registered = (address, data)
                servo.set("registered_instruction", 1)
            return error

        return self._each(packet, register)

    def _action(self, packet: p.Packet) -> list[Reply | None]:
        def act(servo: SimServo) -> int:
            if servo.registered is None:
                return p.INSTRUCTION_ERROR
            error = servo.write(*servo.registered)
            servo.registered = None
            servo.set("registered_instruction", 0)
            return error

        return self._each(packet, act)

    def _reboot(self, packet: p.Packet) -> list[Reply | None]:
        replies = []
        for servo in self._addressed(packet):
            if packet.servo_id != p.BROADCAST_ID:
                replies.append(self._status(servo, 0))
            servo.reboot()
        return replies

    def _factory_reset(self, packet: p.Packet) -> list[Reply | None]:
        mode = packet.params[0] if packet.params else 0xFF
        replies = []
        for servo in self._addressed(packet):
            if packet.servo_id == p.BROADCAST_ID and mode == 0xFF:
                continue  # the e-manual: a broadcast reset of everything is refused
            reply = self._status(servo, 0) if packet.servo_id != p.BROADCAST_ID else None
            error = servo.factory_reset(mode)
            replies.append(reply if not error else self._status(servo, error))
        return replies

    def _clear(self, packet: p.Packet) -> list[Reply | None]:
        ok = packet.params[:5] == bytes([0x01, 0x44, 0x58, 0x4C, 0x22])
        return self._each(packet, lambda servo: servo.clear_multi_turn() if ok else p.DATA_RANGE)

    def _reads(self, packet: p.Packet, bulk: bool) -> list[tuple[SimServo, int, bytes, int]]:
        """(servo, error, data, length) for each servo a sync or bulk read asks, in the packet's order."""
        params, out = packet.params, []
        if bulk:
            requests = [(params[k], _word(params, k + 1), _word(params, k + 3)) for k in range(0, len(params) - 4, 5)]
        else:
            address, length = _word(params, 0), _word(params, 2)
            requests = [(servo_id, address, length) for servo_id in params[4:]]
        for servo_id, address, length in requests:
            servo = self._get(servo_id)
            if servo is not None:
                error, data = servo.read(address, length)
                out.append((servo, error, data, length))
        return out

    def _plain_read(self, packet: p.Packet, bulk: bool) -> list[Reply | None]:
        return [self._status(s, error, data, read=True) for s, error, data, _ in self._reads(packet, bulk)]

    def _fast_read(self, packet: p.Packet, bulk: bool) -> list[Reply | None]:
        parts = [(s, s.status_error(error), data if not error else bytes(length))
                 for s, error, data, length in self._reads(packet, bulk) if s.get("status_return_level") > 0]
        return [_fast_reply(parts)] if parts else []

    def _sync_write(self, packet: p.Packet) -> list[Reply | None]:
        address, length = _word(packet.params, 0), _word(packet.params, 2)
        block = packet.params[4:]
        for start in range(0, len(block) - length, length + 1):
            servo = self._get(block[start])
            if servo is not None:
                servo.write(address, block[start + 1 : start + 1 + length])
        return []

    def _bulk_write(self, packet: p.Packet) -> list[Reply | None]:
        params, position = packet.params, 0
        while position + 5 <= len(params):
            servo = self._get(params[position])
            address, length = _word(params, position + 1), _word(params, position + 3)
            data = params[position + 5 : position + 5 + length]
            if servo is not None:
                servo.write(address, data)
            position += 5 + length
        return []


def _word(data: bytes, at: int) -> int:
    return data[at] | (data[at + 1] << 8) if len(data) >= at + 2 else 0


def _fast_reply(parts: list[tuple[SimServo, int, bytes]]) -> Reply:
    """One status packet for a fast read: ERR ID DATA CRC per servo, each CRC the running CRC so far."""
    length = 1 + sum(4 + len(data) for _, _, data in parts)
    packet = bytearray(p.HEADER + bytes([p.BROADCAST_ID, length & 0xFF, length >> 8, p.STATUS]))
    for servo, error, data in parts:
        packet += bytes([error, servo.servo_id]) + data
        crc = p.crc16(bytes(packet))
        packet += bytes([crc & 0xFF, crc >> 8])
    return Reply(parts[0][0], bytes(packet))


_HANDLERS = {
    p.PING: SimServos._ping, p.READ: SimServos._read, p.WRITE: SimServos._write, p.REG_WRITE: SimServos._reg_write,
    p.ACTION: SimServos._action, p.REBOOT: SimServos._reboot, p.FACTORY_RESET: SimServos._factory_reset,
    p.CLEAR: SimServos._clear, p.SYNC_WRITE: SimServos._sync_write,
    p.SYNC_READ: lambda bus, packet: bus._plain_read(packet, bulk=False),
    p.FAST_SYNC_READ: lambda bus, packet: bus._fast_read(packet, bulk=False),
    p.BULK_READ: lambda bus, packet: bus._plain_read(packet, bulk=True),
    p.FAST_BULK_READ: lambda bus, packet: bus._fast_read(packet, bulk=True),
    p.BULK_WRITE: SimServos._bulk_write,
}
