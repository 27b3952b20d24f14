"""Dynamixel Protocol 2.0 on the wire: CRC-16, byte stuffing, packets, and a streaming parser.

Instruction: FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H, LEN = len(params) + 3.
Status: the same with INST = 0x55 followed by ERR. Stuffing: from INST to the end of the params,
every FF FF FD gets an extra FD; LEN and CRC are computed on the stuffed packet (ROBOTIS e-manual,
Protocol 2.0). The parser plays the servo's side: it finds headers in a byte stream, drops a packet
whose bytes arrive with a gap over 1.5 ms, and reports packets whose CRC fails.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
STATUS = 0x55
BROADCAST_ID = 0xFE
MAX_ID = 252
INTER_BYTE_GAP_S = 0.0015
BITS_PER_BYTE = 10  # on the wire: 8 data bits, a start and a stop bit


def wire_time_s(n_bytes: int, baud: int) -> float:
    """Seconds `n_bytes` take on the wire at `baud`."""
    return n_bytes * BITS_PER_BYTE / baud


PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x10
SYNC_READ, SYNC_WRITE, FAST_SYNC_READ = 0x82, 0x83, 0x8A
BULK_READ, BULK_WRITE, FAST_BULK_READ = 0x92, 0x93, 0x9A
INSTRUCTION_NAMES = {
    PING: "ping", READ: "read", WRITE: "write", REG_WRITE: "reg_write", ACTION: "action",
    FACTORY_RESET: "factory_reset", REBOOT: "reboot", CLEAR: "clear", SYNC_READ: "sync_read",
    SYNC_WRITE: "sync_write", FAST_SYNC_READ: "fast_sync_read", BULK_READ: "bulk_read",
    BULK_WRITE: "bulk_write", FAST_BULK_READ: "fast_bulk_read",
}

# Error numbers in bits 0–6 of a status packet's ERR byte; bit 7 is the Alert (hardware error) flag.
RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE, DATA_LENGTH, DATA_LIMIT, ACCESS = range(1, 8)
ALERT = 0x80


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16 of Protocol 2.0 (polynomial 0x8005, init 0, no reflection); `crc` continues a running CRC."""
    for byte in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(data: bytes) -> bytes:
    """Insert an FD after every FF FF FD."""
    out = bytearray()
    for i, byte in enumerate(data):
        out.append(byte)
        if byte == 0xFD and i >= 2 and data[i - 2] == 0xFF and data[i - 1] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(data: bytes) -> bytes:
    """Remove the FD stuffed after every FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(data):
        out.append(data[i])
        stuffed = data[i] == 0xFD and i >= 2 and data[i - 2 : i] == b"\xff\xff" and data[i + 1 : i + 2] == b"\xfd"
        i += 2 if stuffed else 1
    return bytes(out)


def build_packet(servo_id: int, instruction: int, params: bytes = b"", stuffed: bool = True) -> bytes:
    """A complete packet (instruction, or status when instruction is STATUS with ERR first in params)."""
    body = bytes([instruction]) + bytes(params)
    if stuffed:
        body = stuff(body)
    length = len(body) + 2  # + CRC
    packet = HEADER + bytes([servo_id, length & 0xFF, length >> 8]) + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(servo_id, STATUS, bytes([error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """One received instruction packet (params unstuffed); `crc_ok` False when the CRC did not match."""

    servo_id: int
    instruction: int
    params: bytes
    raw: bytes
    crc_ok: bool = True

    @property
    def name(self) -> str:
        return INSTRUCTION_NAMES.get(self.instruction, f"0x{self.instruction:02X}")


class PacketParser:
    """Incremental parser: feed bytes with their arrival time, get complete packets."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._last_byte_s: float | None = None
        self.dropped_for_gap = 0

    def feed(self, data: bytes, now_s: float) -> list[Packet]:
        if self._buffer and self._last_byte_s is not None and now_s - self._last_byte_s > INTER_BYTE_GAP_S:
            self._buffer.clear()  # a gap inside a packet: the servo drops what it has
            self.dropped_for_gap += 1
        self._buffer += data
        self._last_byte_s = now_s
        packets = []
        while True:
            start = self._buffer.find(HEADER[:3])
            if start < 0:
                del self._buffer[: max(0, len(self._buffer) - 2)]
                break
            del self._buffer[:start]
            if len(self._buffer) < 7:
                break
            if self._buffer[3] != 0x00:  # FF FF FD followed by something else: not a header
                del self._buffer[:1]
                continue
            length = self._buffer[5] | (self._buffer[6] << 8)
            if length < 3:
                del self._buffer[:3]
                continue
            total = 7 + length
            if len(self._buffer) < total:
                break
            raw = bytes(self._buffer[:total])
            del self._buffer[:total]
            crc_ok = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
            body = unstuff(raw[7:-2])
            packets.append(Packet(raw[4], body[0], body[1:], raw, crc_ok))
        return packets

    def reset(self) -> None:
        self._buffer.clear()
        self._last_byte_s = None
