"""What the tests (and the benchmarks) build songs and MIDI ports with: small MIDI songs made with mido,
a JACK input that keeps what it receives, and the `pty_only` marker."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence

import mido
import pytest

pty_only = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")

TPQ = 480


def note_track(
    notes: Sequence[tuple[int, float, float]],
    channel: int = 0,
    name: str = "",
    program: int | None = None,
    velocity: int = 100,
    tpq: int = TPQ,
) -> mido.MidiTrack:
    """A track from (pitch, onset in quarter notes, length in quarter notes) triples."""
    events = []
    for pitch, onset, length in notes:
        start = round(onset * tpq)
        events.append((start, 1, mido.Message("note_on", channel=channel, note=pitch, velocity=velocity)))
        events.append((start + round(length * tpq), 0, mido.Message("note_off", channel=channel, note=pitch)))
    events.sort(key=lambda e: (e[0], e[1]))
    track = mido.MidiTrack()
    if name:
        track.append(mido.MetaMessage("track_name", name=name, time=0))
    if program is not None:
        track.append(mido.Message("program_change", channel=channel, program=program, time=0))
    now = 0
    for tick, _, msg in events:
        track.append(msg.copy(time=tick - now))
        now = tick
    return track


def conductor(tempos: Sequence[tuple[float, float]] = ((0, 120),), signatures=((0, 4, 4),), tpq: int = TPQ):
    """Track 0: tempo changes (onset in quarters, bpm) and time signatures (onset, num, den)."""
    events = [(round(q * tpq), mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(bpm))) for q, bpm in tempos]
    events += [
        (round(q * tpq), mido.MetaMessage("time_signature", numerator=n, denominator=d))
        for q, n, d in signatures
    ]
    events.sort(key=lambda e: e[0])
    track = mido.MidiTrack()
    now = 0
    for tick, msg in events:
        track.append(msg.copy(time=tick - now))
        now = tick
    return track


def make_midi(*tracks: mido.MidiTrack, midi_type: int = 1, tpq: int = TPQ) -> mido.MidiFile:
    midi = mido.MidiFile(type=midi_type, ticks_per_beat=tpq)
    midi.tracks.extend(tracks)
    return midi


SCALE = [(60 + step, float(i), 1.0) for i, step in enumerate((0, 2, 4, 5, 7, 9, 11, 12))]


class PolledJackInput:
    """A virtual JACK MIDI input that keeps (arrival time, message) of everything it receives.

    It polls RtMidi's own queue from a thread: a Python callback would run inside JACK's process cycle,
    and on a busy machine it waits there for the interpreter lock and JACK drops the cycle's events.
    """

    def __init__(self, name: str) -> None:
        import rtmidi  # only where a JACK test runs

        self.received: list[tuple[float, mido.Message]] = []
        self._rt = rtmidi.MidiIn(rtmidi.API_UNIX_JACK, "midi-dancer-tests", queue_size_limit=4096)
        self._rt.ignore_types(sysex=True, timing=False, active_sense=True)
        self._rt.open_virtual_port(name)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._stop.is_set():
            while (item := self._rt.get_message()) is not None:
                self.received.append((time.monotonic(), mido.Message.from_bytes(item[0])))
            time.sleep(0.001)

    def close(self) -> None:
        time.sleep(0.2)  # the last messages on their way
        self._stop.set()
        self._thread.join()
        self._rt.close_port()
        self._rt.delete()


def note_events(messages: list) -> list[tuple[str, int, int]]:
    """(type, channel, note) of the note-ons and note-offs among `messages`, in order: what a MIDI
    port test compares between what was sent and what arrived."""
    return [(m.type, m.channel, m.note) for m in messages if m.type in ("note_on", "note_off")]


def short_song(folder) -> str:
    """A 4-s song (the scale, one quarter note each at 120 BPM) saved in `folder`: a show whose length is
    not the point of the test."""
    from pathlib import Path

    path = Path(folder) / "short.mid"
    make_midi(conductor(), note_track(SCALE)).save(path)
    return str(path)


def demo_dance(seconds: float, rig_name: str = "upper-body-8"):
    """(rig, plan, trajectory) of the bundled song planned and retargeted onto a default rig, its
    trajectory cut to the first `seconds`."""
    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.rig.retarget import retarget

    rig = load_rig(rig_name)
    plan = plan_song(song_from_midi(demo_midi(), "demo"))
    trajectory, _ = retarget(plan, rig)
    return rig, plan, trajectory.until(seconds)
