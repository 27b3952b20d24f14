"""Fault injection for the simulated bus: lost or corrupted replies, silent servos, hardware errors.

A plan comes from a TOML file or a one-line spec (`midi-dancer sim --faults ...`):
    drop=0.01,corrupt=0.005,late=0.01,seed=3,silent=2@5.0,overheat=3@10,overload=1@4.5,sag=4@2.0:6.0
(probabilities per reply — `late`: the reply is held back and goes out only when the next instruction
arrives, as from a starved machine or a slow adapter; `silent=ID@T`: servo ID stops answering at T s;
`overheat` / `overload`: that hardware error at T s; `limp=ID@T`: another program switches servo ID's
torque off at T s (as a brown-out reboot does too); `block=ID@T`: servo ID's shaft is held where it is
from T s (a person, a cable: the servo pushes, the joint does not move); `sag=ID@T:VOLTS`: the supply
at servo ID drops by VOLTS at T s; `unplug=T`: the link is cut at T s, as when the adapter is pulled
out — the pty closes.)
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from pathlib import Path

from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import parse_toml, printable, read_text_file
from midi_dancer.planner.music.song import MAX_SONG_SECONDS

from ..dynamixel.control_table import OVERHEATING, OVERLOAD
from ..dynamixel.protocol import MAX_ID
from .bus import SimServos


class FaultError(MidiDancerError):
    """A fault plan that cannot be used."""


@dataclass
class FaultPlan:
    drop: float = 0.0
    corrupt: float = 0.0
    late: float = 0.0
    seed: int = 0
    silent: dict[int, float] = field(default_factory=dict)
    overheat: dict[int, float] = field(default_factory=dict)
    overload: dict[int, float] = field(default_factory=dict)
    sag: dict[int, tuple[float, float]] = field(default_factory=dict)
    limp: dict[int, float] = field(default_factory=dict)
    block: dict[int, float] = field(default_factory=dict)
    unplug: float | None = None  # s: the link is cut (the served pty closes)
    _done: set = field(default_factory=set, repr=False)

    def is_silent(self, servo_id: int, now_s: float) -> bool:
        return servo_id in self.silent and now_s >= self.silent[servo_id]

    def apply_due(self, bus: SimServos, now_s: float) -> None:
        """Trigger the timed faults whose time has come (each once)."""
        timed = {"overheat": self.overheat, "overload": self.overload, "limp": self.limp, "block": self.block,
                 "sag": {servo_id: at for servo_id, (at, _) in self.sag.items()}}
        for kind, table in timed.items():
            for servo_id, at in table.items():
                if now_s < at or (kind, servo_id) in self._done or servo_id not in bus.servos:
                    continue
                self._done.add((kind, servo_id))
                servo = bus.servos[servo_id]
                if kind == "overheat":
                    servo.temperature = servo.get("temperature_limit") + 1.0
                    servo.raise_hardware_error(OVERHEATING)
                elif kind == "overload":
                    servo.raise_hardware_error(OVERLOAD)
                elif kind == "limp":
                    servo.set("torque_enable", 0)
                elif kind == "block":
                    servo.blocked = True
                else:
                    servo.voltage_sag_01v = round(self.sag[servo_id][1] * 10)

    def disturb(self, data: bytes, rng: random.Random) -> bytes | None:
        """A reply as it reaches the controller: lost (None), one byte flipped, or intact."""
        if self.drop and rng.random() < self.drop:
            return None
        if self.corrupt and rng.random() < self.corrupt:
            at = rng.randrange(len(data))
            return data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :]
        return data

    def servo_ids(self) -> set[int]:
        """Every servo ID a fault names."""
        return set(self.silent) | set(self.overheat) | set(self.overload) | set(self.sag) | set(self.limp) | set(
            self.block)

    def is_late(self, rng: random.Random) -> bool:
        """This reply is held back until the next instruction (drawn only when `late` is set)."""
        return bool(self.late) and rng.random() < self.late


MAX_FAULT_TIME_S = MAX_SONG_SECONDS  # a fault later than the longest song never happens
MAX_SAG_VOLTS = 12.0  # more than an X-series supply has


def parse_faults(spec: str | None) -> FaultPlan:
    """A plan from a spec string or a TOML file path (None: no faults)."""
    if not spec:
        return FaultPlan()
    path = Path(spec)
    if path.suffix == ".toml" or path.is_file():
        data = parse_toml(read_text_file(path, FaultError), str(path), FaultError)
        items = [f"{k}={v}" for k, v in data.items() if not isinstance(v, list)]
        items += [f"{k}={v}" for k, values in data.items() if isinstance(values, list) for v in values]
        spec = ",".join(items)
    plan = FaultPlan()
    for part in filter(None, (s.strip() for s in spec.split(","))):
        key, _, value = part.partition("=")
        try:
            _add_fault(plan, key, value)
        except ValueError as exc:
            raise FaultError(f"fault {printable(part)!r}: {exc}") from None
    return plan


def _add_fault(plan: FaultPlan, key: str, value: str) -> None:
    if key in ("drop", "corrupt", "late"):
        setattr(plan, key, _number(value, "a probability", 0.0, 1.0))
    elif key == "seed":
        plan.seed = int(value)
    elif key == "unplug":
        plan.unplug = _time(value)
    elif key in ("silent", "overheat", "overload", "limp", "block"):
        servo_id, _, at = value.partition("@")
        getattr(plan, key)[_servo(servo_id)] = _time(at)
    elif key == "sag":
        servo_id, _, rest = value.partition("@")
        at, _, volts = rest.partition(":")
        plan.sag[_servo(servo_id)] = (_time(at), _number(volts, "a voltage drop (V)", 0.0, MAX_SAG_VOLTS))
    else:
        raise ValueError(f"unknown fault {printable(key)!r} (drop, corrupt, late, seed, silent, overheat, overload, "
                         "limp, block, sag, unplug)")


def _number(text: str, what: str, low: float, high: float) -> float:
    value = float(text)
    if not low <= value <= high:  # also refuses nan
        raise ValueError(f"{what} must be in {low:g}…{high:g} (got {text})")
    return value


def _time(text: str) -> float:
    return _number(text, "a time (s)", 0.0, MAX_FAULT_TIME_S)


def _servo(text: str) -> int:
    servo_id = int(text)
    if not 0 <= servo_id <= MAX_ID:
        raise ValueError(f"a servo ID must be in 0…{MAX_ID} (got {text})")
    return servo_id
