"""Playing the song to a MIDI output port on the performance clock (mido + python-rtmidi)."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from dataclasses import dataclass, field

import mido
from midi_dancer.planner.errors import MidiDancerError

from .clock import DeadlineClock


class MidiPortError(MidiDancerError):
    """A named MIDI port that does not exist."""


def midi_schedule(midi: mido.MidiFile) -> list[tuple[float, mido.Message]]:
    """Every channel message of the song with its time in seconds (mido honours every tempo change)."""
    out, now = [], 0.0
    for message in midi:
        now += message.time
        if not message.is_meta and message.type != "sysex":
            out.append((now, message))
    return out


@contextlib.contextmanager
def c_stderr_silenced():
    """Silence what C libraries write to stderr meanwhile (alsa-lib prints its own line when there is no
    sequencer; the product's one-line message says it instead)."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def output_names() -> list[str]:
    """MIDI output ports; raises OSError (rtmidi.SystemError) when there is no MIDI system."""
    with c_stderr_silenced():
        return list(mido.get_output_names())


def input_names() -> list[str]:
    """MIDI input ports; raises OSError (rtmidi.SystemError) when there is no MIDI system."""
    with c_stderr_silenced():
        return list(mido.get_input_names())


def open_output(name: str | None, warn=lambda text: print(text, file=sys.stderr)):
    """The named output (or the first one), or None with one warning when there is no MIDI system."""
    try:
        names = output_names()
    except Exception as exc:  # rtmidi.SystemError on machines without ALSA/JACK
        warn(f"midi-dancer: warning: no MIDI system available ({exc}); performing without music")
        return None
    if name is not None and name not in names:
        raise MidiPortError(f"no MIDI output named {name!r} (outputs: {', '.join(names) or 'none'})")
    if not names:
        warn("midi-dancer: warning: no MIDI output port; performing without music")
        return None
    return mido.open_output(name or names[0])


@dataclass
class MidiPlayer:
    """Sends the schedule on its own thread, each message at clock time `offset_s + t` (give it its own
    DeadlineClock with the performance's start, so both run on one clock)."""

    port: object
    schedule: list[tuple[float, mido.Message]]
    clock: DeadlineClock
    offset_s: float = 0.0
    sent: list[tuple[float, float]] = field(default_factory=list)  # (scheduled, actual) seconds
    _stop: threading.Event = field(default_factory=threading.Event)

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
