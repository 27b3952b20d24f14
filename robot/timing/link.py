"""A member of an Ableton Link session: the shared beat, tempo and transport of a show's DAW and robots.

Link (aalink, an optional dependency: `pip install 'midi-dancer[link]'`) shares tempo and beat *phase*
within a bar of `quantum` beats between peers on the local network (multicast discovery); every peer
has its own beat numbers, but its bar lines fall at the same instants as every other peer's that uses
the same quantum. Start/stop sync shares the transport (playing or not).

aalink needs an asyncio event loop; it runs on a thread of its own here, and the session is read in
plain calls (`state`): the beat now, paired with `time.monotonic()` read around it — Link's own clock
is not the monotonic clock (on Linux it is CLOCK_MONOTONIC_RAW, with another origin), and the beat
map is retaken fresh whenever it is needed, so the two clocks' rates never drift apart in it.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

from midi_dancer.errors import MidiDancerError

JOIN_TIMEOUT_S = 5.0  # the Link thread must be up this soon
DISCOVERY_S = 1.0  # a peer joining waits this long for the session's other peers (a DAW answers in ~0.2 s)
ENABLE_DELAY_S = 0.5  # between making the peer and joining: without it a joining peer's own tempo could take
# a running session over (aalink issue #7: 500 ms cures it, 200 ms does not)


@dataclass(frozen=True)
class LinkState:
    """The session at one instant: `beat` (this peer's beats, quarter notes) at monotonic time `at_s`."""

    at_s: float
    beat: float
    tempo_bpm: float
    playing: bool
    peers: int
    quantum: float

    def beat_at(self, t_s: float) -> float:
        """The beat at monotonic time `t_s`, at the present tempo."""
        return self.beat + (t_s - self.at_s) * self.tempo_bpm / 60.0

    def time_of_beat(self, beat: float) -> float:
        """When (monotonic s) `beat` comes, at the present tempo."""
        return self.at_s + (beat - self.beat) * 60.0 / self.tempo_bpm

    def next_bar(self, t_s: float) -> float:
        """The first bar line (a beat, a multiple of the quantum) at or after monotonic time `t_s`."""
        beat = self.beat_at(t_s)
        bars = -(-beat // self.quantum)  # ceil
        return float(bars * self.quantum)


def link_available() -> bool:
    try:
        import aalink  # noqa: F401
    except ImportError:
        return False
    return True


class LinkSession:
    """This process's peer in the Link session, with start/stop sync on; `close()` leaves it.

    `bpm` is only this peer's tempo while it is alone: a peer that joins a running session takes the
    session's tempo and phase. Use as a context manager, or `open()`/`close()`."""

    def __init__(self, bpm: float = 120.0, quantum: float = 4.0) -> None:
        self.bpm, self.quantum = float(bpm), float(quantum)
        self._link = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def open(self) -> LinkSession:
        try:
            from aalink import Link
        except ImportError:
            raise MidiDancerError("--link needs the aalink package: pip install 'midi-dancer[link]'") from None
        up = threading.Event()
        failure: list[BaseException] = []

        def run() -> None:
            loop = asyncio.new_event_loop()
            self._loop = loop

            async def join() -> None:
                link = Link(self.bpm)
                link.quantum = self.quantum
                link.start_stop_sync_enabled = True
                await asyncio.sleep(ENABLE_DELAY_S)
                link.enabled = True
                self._link = link

            try:
                loop.run_until_complete(join())
            except BaseException as exc:  # noqa: BLE001 - reported to the opener below
                failure.append(exc)
                up.set()
                loop.close()
                return
            up.set()
            loop.run_forever()
            loop.close()

        self._thread = threading.Thread(target=run, name="ableton-link", daemon=True)
        self._thread.start()
        if not up.wait(JOIN_TIMEOUT_S) or failure:
            why = failure[0] if failure else "no answer"
            raise MidiDancerError(f"cannot join the Ableton Link session ({why})")
        return self

    def state(self) -> LinkState:
        """The session now (beat, tempo, transport, peers)."""
        link = self._require()
        with self._lock:
            before = time.monotonic()
            beat = float(link.beat)
            after = time.monotonic()
            return LinkState((before + after) / 2.0, beat, float(link.tempo), bool(link.playing),
                             int(link.num_peers), self.quantum)

    def set_quantum(self, quantum: float) -> None:
        """Beats per bar for phase (the song's meter, in quarter notes)."""
        self.quantum = float(quantum)
        self._require().quantum = self.quantum

    def set_tempo(self, bpm: float) -> None:
        """Propose a tempo to the whole session (every peer follows it)."""
        self._require().tempo = float(bpm)

    def set_playing(self, playing: bool) -> None:
        """Start or stop the session's transport (with start/stop sync, for every peer that uses it)."""
        self._require().playing = bool(playing)

    def _require(self):
        if self._link is None:
            raise MidiDancerError("the Link session is not open")
        return self._link

    def close(self) -> None:
        link, loop = self._link, self._loop
        if link is not None:
            link.enabled = False
        if loop is not None and self._thread is not None:
            loop.call_soon_threadsafe(loop.stop)
            self._thread.join(timeout=JOIN_TIMEOUT_S)
        self._link = None  # aalink's destructor stops its threads (with the GIL released)

    def __enter__(self) -> LinkSession:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def joined_session(bpm: float, discovery_s: float = DISCOVERY_S) -> Iterator[LinkSession]:
    """This process's peer, joined: it first waits up to `discovery_s` for the session's other peers, so a
    running session's tempo is taken, not ours (`bpm` holds only while this peer is alone); left at the
    end."""
    with LinkSession(bpm) as session:
        deadline = time.monotonic() + discovery_s
        while session.state().peers == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        yield session
