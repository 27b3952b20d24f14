"""The SDK's Protocol 2.0 packet handler, with reads that accept only the reply they asked for.

The SDK's `readRx` (used by every group sync read) takes the first valid status packet from the right
ID. When a request timed out and its reply came late — a busy machine, a slow adapter, the simulator
starved of CPU — that late reply is the first packet the *next* read sees: a Present Position reply
was read as Hardware Error Status (garbage bits: a false emergency stop) and the other way round. A
status packet carries no address, but it does carry its length: a read of N bytes must get LENGTH =
N + 4 (instruction, error, data, CRC). Any other packet is skipped, and the read goes on waiting for
its own reply within the same timeout.

Single reads (`readTxRx`, and so `read1ByteTxRx` …: check, scan, setup, calibrate, latency) go the same
way: the SDK's version takes any status packet from that ID, and sliced a short one as a longer item
(an IndexError in `read4ByteTxRx`, or a false "at tick 0"). `read_bytes` adds retries. So do pings and
register writes (`txRxPacket`): a ping's reply has 3 data bytes, a write's none; the SDK took any
reply from the ID — a late read's reply as a write's (its error byte as the write's result).

Length is the only thing a reply says of its request, so the reads a show makes have lengths of their
own (reads.py): a late reply of one item is never read as another.
"""

from __future__ import annotations

from dynamixel_sdk import COMM_SUCCESS, DXL_MAKEWORD
from dynamixel_sdk.protocol2_packet_handler import (
    BROADCAST_ID,
    INST_PING,
    INST_WRITE,
    PKT_ERROR,
    PKT_ID,
    PKT_INSTRUCTION,
    PKT_LENGTH_H,
    PKT_LENGTH_L,
    PKT_PARAMETER0,
    Protocol2PacketHandler,
)

from .reads import PING_REPLY_BYTES, WRITE_REPLY_BYTES

STATUS_OVERHEAD = 4  # instruction, error and CRC bytes counted in a status packet's LENGTH


class CheckedPacketHandler(Protocol2PacketHandler):
    """Protocol2PacketHandler whose `readRx` skips status packets of another ID or another length."""

    def readRx(self, port, dxl_id: int, length: int) -> tuple[list[int], int, int]:  # noqa: N802 - SDK name
        while True:
            rxpacket, result = self.rxPacket(port, False)
            if result != COMM_SUCCESS:
                return [], result, 0
            size = DXL_MAKEWORD(rxpacket[PKT_LENGTH_L], rxpacket[PKT_LENGTH_H]) - STATUS_OVERHEAD
            if rxpacket[PKT_ID] == dxl_id and size == length:
                return list(rxpacket[PKT_PARAMETER0 + 1 : PKT_PARAMETER0 + 1 + length]), result, rxpacket[PKT_ERROR]

    def txRxPacket(self, port, txpacket: list[int]):  # noqa: N802 - the SDK's name
        """The SDK's, but a ping or a write takes only a reply of its own length from its ID (a read's
        reply — late from an earlier request — is skipped); other instructions as the SDK does."""
        expected = {INST_PING: PING_REPLY_BYTES, INST_WRITE: WRITE_REPLY_BYTES}.get(txpacket[PKT_INSTRUCTION])
        if expected is None or txpacket[PKT_ID] == BROADCAST_ID:
            return super().txRxPacket(port, txpacket)
        result = self.txPacket(port, txpacket)
        if result != COMM_SUCCESS:
            return None, result, 0
        port.setPacketTimeout(STATUS_OVERHEAD + 7 + expected)  # as the SDK: header, ID, LENGTH and the rest
        while True:
            rxpacket, result = self.rxPacket(port, False)
            if result != COMM_SUCCESS:
                return rxpacket, result, 0
            size = DXL_MAKEWORD(rxpacket[PKT_LENGTH_L], rxpacket[PKT_LENGTH_H]) - STATUS_OVERHEAD
            if rxpacket[PKT_ID] == txpacket[PKT_ID] and size == expected:
                return rxpacket, result, rxpacket[PKT_ERROR]

    def readTxRx(self, port, dxl_id: int, address: int, length: int) -> tuple[list[int], int, int]:  # noqa: N802
        result = self.readTx(port, dxl_id, address, length)
        if result != COMM_SUCCESS:
            return [], result, 0
        return self.readRx(port, dxl_id, length)


def read_bytes(packets: Protocol2PacketHandler, port, servo_id: int, address: int, length: int,
               tries: int = 3) -> bytes | None:
    """`length` bytes of one servo's control table from `address`, asked up to `tries` times; None when no
    valid reply came. (A late reply is told from the right one only by its length: a caller reading
    several items reads them as blocks of different lengths — see check.py.)"""
    for _ in range(tries):
        data, result, _ = packets.readTxRx(port, servo_id, address, length)
        if result == COMM_SUCCESS and len(data) == length:
            return bytes(data)
    return None
