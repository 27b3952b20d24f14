"""MIDI ports (mido + python-rtmidi): their names, opening an output, and "no MIDI system" said in one line."""

from __future__ import annotations

import contextlib
import os
import sys

import mido
from midi_dancer.errors import MidiDancerError


class MidiPortError(MidiDancerError):
    """A named MIDI port that does not exist."""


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
