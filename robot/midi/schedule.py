"""A song as the MIDI messages to send and when: its own messages (`midi_schedule`), and with MIDI clock
as a DAW sends it (`schedule_with_clock`: live rehearsals from a file, the tests)."""

from __future__ import annotations

import mido
import numpy as np
from midi_dancer.planner.music.timing import TempoMap

from .clock import CLOCKS_PER_QUARTER


def midi_schedule(midi: mido.MidiFile) -> list[tuple[float, mido.Message]]:
    """Every channel message of the song with its time in seconds (mido honours every tempo change)."""
    out, now = [], 0.0
    for message in midi:
        now += message.time
        if not message.is_meta and message.type != "sysex":
            out.append((now, message))
    return out


def schedule_from(schedule: list[tuple[float, mido.Message]], from_s: float) -> list[tuple[float, mido.Message]]:
    """The schedule from song time `from_s` on (a start at a bar): the notes from there; the messages that
    set the channels up before it (programs, controllers, pitch bend) at `from_s`, so they sound right."""
    if from_s <= 0:
        return schedule
    setup = [(from_s, m) for t, m in schedule if t < from_s and m.type not in ("note_on", "note_off")]
    return setup + [(t, m) for t, m in schedule if t >= from_s]


def schedule_with_clock(midi: mido.MidiFile) -> list[tuple[float, mido.Message]]:
    """The song's messages with their times (s) and MIDI clock as a DAW sends it: Start, 24 clocks per
    quarter note on the song's tempo map, Stop after the last message."""
    schedule = midi_schedule(midi)
    tempo = tempo_map(midi)
    end = max((t for t, _ in schedule), default=0.0) + 0.5
    clock_ticks = np.arange(0.0, float(tempo.ticks(end)) + 1, midi.ticks_per_beat / CLOCKS_PER_QUARTER)
    clocks = [(float(t), mido.Message("clock")) for t in tempo.seconds(clock_ticks)]
    return sorted([(0.0, mido.Message("start")), *clocks, *schedule, (end, mido.Message("stop"))],
                  key=lambda x: x[0])


def tempo_map(midi: mido.MidiFile) -> TempoMap:
    """The song's tempo changes (from every track's Set Tempo events), as a TempoMap."""
    changes, tick = [], 0
    for message in mido.merge_tracks(midi.tracks):
        tick += message.time
        if message.type == "set_tempo":
            changes.append((tick, message.tempo))
    return TempoMap.from_changes(midi.ticks_per_beat, changes)
