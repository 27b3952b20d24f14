"""Playing a schedule of MIDI messages to an output port on its own thread, on the show's clock."""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass, field

import mido

from ..deadlines import DeadlineClock


@dataclass
class MidiPlayer:
    """Sends the schedule on its own thread, each message at clock time `offset_s + t` (give it its own
    DeadlineClock with the performance's start, so both run on one clock). `latency_s`: how long after
    a message its sound is heard (the port's own `latency_s`, e.g. the built-in synth's audio buffer;
    0 for a MIDI port) — the performer sends that much early."""

    port: object
    schedule: list[tuple[float, mido.Message]]
    clock: DeadlineClock
    offset_s: float = 0.0
    sent: list[tuple[float, float]] = field(default_factory=list)  # (scheduled, actual) seconds
    _stop: threading.Event = field(default_factory=threading.Event)

    @property
    def latency_s(self) -> float:
        return float(getattr(self.port, "latency_s", 0.0))

    def start(self) -> MidiPlayer:
        self._thread = threading.Thread(target=self._run, name="midi-out", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        for t, message in self.schedule:
            if self._stop.is_set():
                break
            self.clock.wait_until(self.offset_s + t)
            self.port.send(message)
            self.sent.append((self.offset_s + t, self.clock.elapsed()))

    def stop(self) -> None:
        self._stop.set()
        if hasattr(self, "_thread"):
            self._thread.join(timeout=1.0)
        with contextlib.suppress(Exception):  # a closed or fake port may not support it
            self.port.reset()  # all notes off
