"""Recording a simulated session: every instruction received, and every servo's true state at 1 kHz.

Saved as NPZ: `t_s` (k,), `ids` (N,), `position_ticks`, `trajectory_ticks`, `goal_ticks` (k, N) floats,
`torque` (k, N) bools, the instructions as `instr_t_s`, `instr_raw` (hex strings), `instr_name`, and
(with every `--record`) `started_at_s`, the monotonic clock at simulated time 0.
`load_recording` reads it back; `decode_instructions` parses the raw bytes again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from midi_dancer.planner.inputs import archive_problem

from ..dynamixel import protocol as p
from ..output_file import replacing
from .bus import SimServos

MAX_RECORD_BYTES = 4 << 30  # a 1 kHz record of 8 servos is ~100 MB for 5 minutes (a 2-hour show: ~2.4 GB)
BLOCK_ROWS = 4096  # samples kept per block (4 s at 1 kHz)


@dataclass
class Recorder:
    """The servos' true state every `every_s`, kept in numpy blocks: no Python object per sample, so a
    long session gives the garbage collector nothing to scan (a list of tuples per millisecond did: full
    collections of 50 ms and more in the simulator, which starved it)."""

    every_s: float = 0.001
    times: list[float] = field(default_factory=list)
    ids: list[int] = field(default_factory=list)
    instructions: list[tuple[float, str, str]] = field(default_factory=list)
    _next: float = 0.0
    _blocks: list[np.ndarray] = field(default_factory=list)  # (BLOCK_ROWS, servos, 4): motor, traj, goal, torque

    def sample(self, now_s: float, bus: SimServos) -> None:
        if now_s + 1e-9 < self._next:
            return
        self._next = now_s + self.every_s
        if not self.ids:
            self.ids = sorted(bus.servos)
        row = len(self.times) % BLOCK_ROWS
        if row == 0:
            self._blocks.append(np.empty((BLOCK_ROWS, len(self.ids), 4)))
        self.times.append(now_s)
        self._state(bus, self._blocks[-1][row])

    def refresh(self, bus: SimServos) -> None:
        """An instruction changed the servos between two samples: the latest row takes their new state (so
        a torque-off just before the end is in the record)."""
        if self.times:
            self._state(bus, self._blocks[-1][(len(self.times) - 1) % BLOCK_ROWS])

    def _state(self, bus: SimServos, row: np.ndarray) -> None:
        for n, servo_id in enumerate(self.ids):
            s = bus.servos.get(servo_id)
            row[n] = (s.motor, s.traj, s.goal, s.torque) if s else (np.nan, np.nan, np.nan, 0.0)

    def instruction(self, now_s: float, packet: p.Packet) -> None:
        self.instructions.append((now_s, packet.raw.hex(), packet.name))

    def arrays(self) -> dict[str, np.ndarray]:
        """The recording as the arrays `save` writes and `load_recording` returns."""
        arrays = {
            "t_s": np.array(self.times), "ids": np.array(self.ids, dtype=np.int64),
            "instr_t_s": np.array([i[0] for i in self.instructions]),
            "instr_raw": np.array([i[1] for i in self.instructions], dtype=str),
            "instr_name": np.array([i[2] for i in self.instructions], dtype=str),
        }
        if self.times:
            rows = np.concatenate(self._blocks)[: len(self.times)]
            for k, name in enumerate(("position_ticks", "trajectory_ticks", "goal_ticks")):
                arrays[name] = rows[:, :, k].copy()
            arrays["torque"] = rows[:, :, 3] != 0
        return arrays

    def save(self, path: str | Path, started_at_s: float | None = None) -> Path:
        """Write the NPZ; `started_at_s`: the monotonic clock at simulated time 0 (as `started_at_s`), so
        another process can line the record up with its own times."""
        return save_recording(path, self.arrays(), started_at_s)


def save_recording(path: str | Path, arrays: dict[str, np.ndarray], started_at_s: float | None = None) -> Path:
    """Write a recording's arrays (`Recorder.arrays`) as NPZ, with `started_at_s` when given."""
    out = Path(path)
    extra = {} if started_at_s is None else {"started_at_s": np.array(started_at_s)}
    with replacing(out) as temporary:
        np.savez_compressed(temporary, **arrays, **extra)
    return out


def load_recording(path: str | Path) -> dict[str, np.ndarray]:
    """A record `save_recording` wrote; ValueError (naming what is wrong) for a FIFO, a device, a file
    that is not an .npz or one that unpacks to more than MAX_RECORD_BYTES."""
    problem = archive_problem(path, MAX_RECORD_BYTES, "a simulator record")
    if problem is not None:
        raise ValueError(problem)
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def decode_instructions(recording: dict[str, np.ndarray]) -> list[p.Packet]:
    """The recorded instruction packets, parsed again from their bytes."""
    parser = p.PacketParser()
    return [pkt for raw in recording["instr_raw"] for pkt in parser.feed(bytes.fromhex(str(raw)), 0.0)]
