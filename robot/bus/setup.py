"""Giving a new servo its ID and baud rate, one servo at a time, with a confirmation before each
EEPROM write. A new X-series servo answers as ID 1 at 57600 baud."""

from __future__ import annotations

from collections.abc import Callable

from dynamixel_sdk import COMM_SUCCESS
from midi_dancer.errors import MidiDancerError

from ..dynamixel.control_table import BAUD_RATE, FACTORY_BAUD, ID, INDEX_BY_BAUD, PORT_BAUDS, TORQUE_ENABLE
from ..dynamixel.models import BY_NUMBER
from ..dynamixel.protocol import MAX_ID
from .driver import BusError, open_port
from .packets import CheckedPacketHandler


def setup_servo(port_name: str, new_id: int, new_baud: int | None = None, from_id: int = 1,
                from_baud: int = FACTORY_BAUD, confirm: Callable[[str], bool] = lambda question: True,
                say: Callable[[str], None] = print) -> str:
    """Change one servo's ID (and baud rate); returns a summary line. Refuses to give an ID that another
    servo already has (at the old or the new baud rate)."""
    if not 0 <= new_id <= MAX_ID:
        raise MidiDancerError(f"--id: {new_id} is outside 0–{MAX_ID}")
    if new_baud is not None and new_baud not in PORT_BAUDS:
        raise MidiDancerError(f"baud {new_baud} is not one of {', '.join(map(str, PORT_BAUDS))}")
    port, packets = open_port(port_name), CheckedPacketHandler()
    try:
        return _setup(port, packets, new_id, new_baud or from_baud, from_id, from_baud, confirm, say)
    finally:
        port.closePort()


def _ids_at(port, packets, baud: int) -> dict[int, int]:
    port.setBaudRate(baud)
    found, result = packets.broadcastPing(port)
    return {sid: model for sid, (model, _) in found.items()} if result == COMM_SUCCESS else {}


def _setup(port, packets, new_id, new_baud, from_id, from_baud, confirm, say) -> str:
    here = _ids_at(port, packets, from_baud)
    if from_id not in here:
        raise BusError(f"no servo answers as ID {from_id} at {from_baud} baud (new servos are ID 1 at {FACTORY_BAUD})")
    model = BY_NUMBER.get(here[from_id])
    name = model.name if model else f"model {here[from_id]}"
    taken = {sid for sid in here if sid != from_id}
    if new_baud != from_baud:
        taken |= set(_ids_at(port, packets, new_baud))
    port.setBaudRate(from_baud)
    if new_id != from_id and new_id in taken:
        raise MidiDancerError(f"ID {new_id} is already used by another servo on this bus: two servos must never "
                              "share an ID")
    current_id = from_id
    if new_id != from_id:
        if not confirm(f"Change servo {from_id} ({name}) ID {from_id} → {new_id}? [y/N] "):
            return "nothing changed"
        _torque_off(port, packets, from_id)
        result, error = packets.write1ByteTxRx(port, from_id, ID, new_id)
        if result != COMM_SUCCESS or error:
            raise BusError(f"servo {from_id}: writing the ID failed ({packets.getTxRxResult(result)})")
        current_id = new_id
        say(f"servo {from_id} is now ID {new_id}")
    if new_baud != from_baud:
        if not confirm(f"Change servo {current_id} ({name}) baud {from_baud} → {new_baud}? [y/N] "):
            return f"servo {current_id} ({name}) at {from_baud} baud (baud not changed)"
        _torque_off(port, packets, current_id)
        result, _ = packets.write1ByteTxRx(port, current_id, BAUD_RATE, INDEX_BY_BAUD[new_baud])
        if result != COMM_SUCCESS:
            raise BusError(f"servo {current_id}: writing the baud rate failed ({packets.getTxRxResult(result)})")
        port.setBaudRate(new_baud)
    number, result, _ = packets.ping(port, current_id)
    if result != COMM_SUCCESS:
        raise BusError(f"servo {current_id} does not answer at {new_baud} baud after the change")
    return f"servo {current_id} ({name}) answers at {new_baud} baud"


def _torque_off(port, packets, servo_id: int) -> None:
    """EEPROM is writable only with torque off: turned off only once the user said yes to a write."""
    result, _ = packets.write1ByteTxRx(port, servo_id, TORQUE_ENABLE, 0)
    if result != COMM_SUCCESS:
        raise BusError(f"servo {servo_id}: turning torque off failed ({packets.getTxRxResult(result)})")
