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

from ..dynamixel import protocol as p
from ..output_file import replacing
from .bus import SimBus


@dataclass
class Recorder:
    every_s: float = 0.001
    times: list[float] = field(default_factory=list)
    rows: list[list[tuple[float, float, float, bool]]] = field(default_factory=list)
    ids: list[int] = field(default_factory=list)
    instructions: list[tuple[float, str, str]] = field(default_factory=list)
    _next: float = 0.0

    def sample(self, now_s: float, bus: SimBus) -> None:
        if now_s + 1e-9 < self._next:
            return
        self._next = now_s + self.every_s
        if not self.ids:
            self.ids = sorted(bus.servos)
        self.times.append(now_s)
        self.rows.append(self._state(bus))

    def refresh(self, bus: SimBus) -> None:
        """An instruction changed the servos between two samples: the latest row takes their new state (so
        a torque-off just before the end is in the record)."""
        if self.rows:
            self.rows[-1] = self._state(bus)

    def _state(self, bus: SimBus) -> list[tuple[float, float, float, bool]]:
        servos = [bus.servos.get(i) for i in self.ids]
        return [(s.motor, s.traj, s.goal, s.torque) if s else (np.nan, np.nan, np.nan, False) for s in servos]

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
        if self.rows:
            rows = np.array(self.rows, dtype=object).reshape(len(self.rows), len(self.ids), 4)
            for k, name in enumerate(("position_ticks", "trajectory_ticks", "goal_ticks")):
                arrays[name] = rows[:, :, k].astype(np.float64)
            arrays["torque"] = rows[:, :, 3].astype(bool)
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
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def decode_instructions(recording: dict[str, np.ndarray]) -> list[p.Packet]:
    """The recorded instruction packets, parsed again from their bytes."""
    parser = p.PacketParser()
    return [pkt for raw in recording["instr_raw"] for pkt in parser.feed(bytes.fromhex(str(raw)), 0.0)]
