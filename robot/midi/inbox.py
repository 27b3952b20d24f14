"""MIDI coming in, for the live loop: `Inbox`es hold messages with their arrival times (monotonic s).

`PortInbox` reads an rtmidi port (polled every millisecond, arrival times rebuilt from RtMidi's own
intervals); `ScriptedInbox` releases a schedule of messages at their times (rehearsal from a file, the
tests). `DelayedThru` forwards what arrives to a synth, `delay_s` later (the --delay mode's music).
"""

from __future__ import annotations

import heapq
import threading
import time
from collections import deque
from collections.abc import Callable

import mido

MAX_MESSAGES_PER_FRAME = 256
INBOX_SIZE = 8192  # beyond this the oldest waiting messages are dropped (a flood)
RTMIDI_QUEUE = 4096  # messages RtMidi holds between two polls
OFFSET_CREEP_S = 0.0005  # the arrival-time anchor may move later by this per poll (clock drift)
PORT_CHECK_S = 2.0  # while the input is silent, check this often that its port still exists ...
PORT_SILENT_S = 1.0  # ... once it has been silent this long


class DelayedThru:
    """Forward messages to an output port `delay_s` after they arrived, on a thread of its own."""

    def __init__(self, port, delay_s: float, now: Callable[[], float] = time.monotonic) -> None:
        self.port, self.delay_s, self.now = port, delay_s, now
        self._queue: list[tuple[float, int, mido.Message]] = []
        self._count = 0
        self._wake = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="midi-thru", daemon=True)
        self._thread.start()

    def send(self, message: mido.Message, arrival: float) -> None:
        if self.delay_s <= 0:
            self.port.send(message)
            return
        with self._wake:
            self._count += 1
            heapq.heappush(self._queue, (arrival + self.delay_s, self._count, message))
            self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._stop and (not self._queue or self._queue[0][0] > self.now()):
                    self._wake.wait(None if not self._queue else max(0.0, self._queue[0][0] - self.now()))
                if self._stop:
                    return
                _, _, message = heapq.heappop(self._queue)
            self.port.send(message)

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=1.0)
        self.port.reset()  # all notes off on the synth


class Inbox:
    """Messages waiting for the control loop, each with its arrival time (monotonic seconds)."""

    def __init__(self, thru: DelayedThru | None = None) -> None:
        self.messages: deque[tuple[mido.Message, float]] = deque(maxlen=INBOX_SIZE)
        self.thru = thru

    def put(self, message: mido.Message, arrival: float) -> None:
        self.messages.append((message, arrival))
        if self.thru is not None and not message.is_realtime:
            self.thru.send(message, arrival)

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        out = []
        while self.messages and len(out) < limit:
            out.append(self.messages.popleft())
        return out

    def begin(self, start: float) -> None:
        """The session starts at monotonic time `start` (a script counts its times from there)."""

    def alive(self) -> bool:
        return True

    def finished(self) -> bool:
        """No more input will come (a script that has run out)."""
        return False

    def close(self) -> None:
        if self.thru is not None:
            self.thru.close()


class PortInbox(Inbox):
    """An rtmidi input port, read without a callback.

    A Python callback would run on RtMidi's thread — for JACK, inside JACK's process cycle — and wait
    there for the interpreter lock while the control loop plans, and JACK drops the cycle's events. So
    RtMidi queues the messages itself (with the time between them) and the loop takes them every
    millisecond; arrival times are rebuilt from those intervals, anchored to the monotonic clock by the
    smallest delay seen between a message and the poll that took it. The port's presence is checked
    while the input is silent (a port that sends is alive).
    """

    def __init__(self, name: str, thru: DelayedThru | None = None, now: Callable[[], float] = time.monotonic):
        import rtmidi

        super().__init__(thru)
        self.name, self.now = name, now
        api = getattr(rtmidi, f"API_{mido.backend.api}") if mido.backend.api else rtmidi.API_UNSPECIFIED
        self._rt = rtmidi.MidiIn(api, "midi-dancer", queue_size_limit=RTMIDI_QUEUE)
        self._rt.ignore_types(sysex=True, timing=False, active_sense=True)  # keep MIDI clock
        self._rt.open_port(self._rt.get_ports().index(name))
        self._rt_clock = 0.0  # seconds since the first message, from RtMidi's intervals
        self._offset: float | None = None  # monotonic − RtMidi clock
        self._last_message = self._last_check = now()
        self._alive = True

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        polled = self.now()
        raw = []
        while len(raw) < INBOX_SIZE and (item := self._rt.get_message()) is not None:
            data, delta = item
            self._rt_clock += delta
            raw.append((data, self._rt_clock))
        if raw:
            lag = polled - raw[-1][1]
            self._offset = lag if self._offset is None else min(lag, self._offset + OFFSET_CREEP_S)
            self._last_message = polled
            for data, t in raw:
                try:
                    self.put(mido.Message.from_bytes(data), t + self._offset)
                except ValueError:  # not a MIDI message mido knows: ignore it
                    continue
        return super().take(limit)

    def alive(self) -> bool:
        """Whether the port still exists; looked up (on this port's own client: a new client would make
        JACK reorder its graph and drop events) every PORT_CHECK_S while the input is silent."""
        now = self.now()
        if self._alive and now - self._last_message >= PORT_SILENT_S and now - self._last_check >= PORT_CHECK_S:
            self._last_check = now
            try:
                self._alive = self.name in self._rt.get_ports()
            except Exception:  # noqa: BLE001 - the MIDI system itself went away
                self._alive = False
        return self._alive

    def close(self) -> None:
        self._rt.close_port()
        self._rt.delete()
        super().close()


class ScriptedInbox(Inbox):
    """Messages released at given times (seconds after `begin`): a file played in, or a test's script."""

    def __init__(self, schedule: list[tuple[float, mido.Message]], thru: DelayedThru | None = None,
                 now: Callable[[], float] = time.monotonic, vanish_at_s: float | None = None) -> None:
        super().__init__(thru)
        self.schedule, self.now, self.vanish_at_s = sorted(schedule, key=lambda x: x[0]), now, vanish_at_s
        self._next, self._start = 0, None

    def begin(self, start: float) -> None:
        self._start = start

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        if self._start is not None:
            now = self.now() - self._start
            while self._next < len(self.schedule) and self.schedule[self._next][0] <= now:
                t, message = self.schedule[self._next]
                self._next += 1
                if self.vanish_at_s is None or t < self.vanish_at_s:
                    self.put(message, self._start + t)
        return super().take(limit)

    def alive(self) -> bool:
        return self.vanish_at_s is None or self._start is None or self.now() - self._start < self.vanish_at_s

    def finished(self) -> bool:
        return self._next >= len(self.schedule) and not self.messages
