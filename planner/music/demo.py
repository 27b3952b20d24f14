"""The bundled demo song: the opening of Bach's *Air* (Orchestral Suite No. 3 in D, BWV 1068).

The paper animated this piece. The project writes its own small arrangement from the note lists below
(no third-party file): the first violin's melody, a bass line in octave leaps as in the original, and a
soft kick/snare pulse as the rhythm track, at ♩ = 60 in 4/4.

Notation: tokens `PITCH:BEATS` (PITCH like F#5, Bb3, C5, or `r` for a rest; BEATS a number or fraction
of quarter notes), `|` between bars (each bar is checked to last 4 beats), a trailing `~` ties a note
to the next token of the same pitch.
"""

from __future__ import annotations

from fractions import Fraction

import mido

from .pitch import note_number

TITLE = "Air (Orchestral Suite No. 3, BWV 1068) - opening"
BPM = 60
BEATS_PER_BAR = 4
TICKS_PER_QUARTER = 480

MELODY = """
F#5:4~ |
F#5:1/2 B5:1/4 G5:1/4 E5:1/4 D5:1/4 C#5:1/4 D5:1/4 C#5:1 A4:1 |
A5:2~ A5:1/4 F#5:1/4 C5:1/4 B4:1/4 E5:1/4 D#5:1/4 A5:1/4 G5:1/4 |
G5:2~ G5:1/4 E5:1/4 B4:1/4 A4:1/4 D5:1/4 C#5:1/4 G5:1/4 F#5:1/4 |
F#5:3/2 G#5:1/4 A5:1/4 D5:1/2 D5:1/8 E5:1/8 F#5:1/2 E5:1/4 E5:1/4 D5:1/4 |
C#5:1/4 B4:1/4 B4:1/8 C#5:1/8 D5:3/4 C#5:1/4 B4:1/4 A4:2 |
"""

BASS = """
D3:1/2 D2:1/2 C#3:1/2 C#2:1/2 B2:1/2 B1:1/2 A2:1/2 A1:1/2 |
G2:1/2 G1:1/2 F#2:1/2 F#1:1/2 E2:1/2 E1:1/2 A2:1/2 A1:1/2 |
F#2:1/2 F#1:1/2 F#2:1/2 F#1:1/2 D2:1/2 D1:1/2 B1:1/2 B2:1/2 |
E2:1/2 E1:1/2 E2:1/2 E1:1/2 E2:1/2 E1:1/2 A1:1/2 A2:1/2 |
D2:1/2 D1:1/2 D2:1/2 D1:1/2 B1:1/2 B2:1/2 E2:1/2 E1:1/2 |
A1:1/2 A2:1/2 E2:1/2 E1:1/2 A1:2 |
"""

KICK, SNARE = 36, 38  # General MIDI drum keys on channel 10
PULSE = "|".join([f" {KICK}:1 {SNARE}:1 {KICK}:1 {SNARE}:1 "] * 6)

def parse_notes(text: str) -> list[tuple[int | None, Fraction, Fraction]]:
    """(pitch or None for a rest, onset in beats, length in beats) for every note of a note list."""
    notes: list[tuple[int | None, Fraction, Fraction]] = []
    now = Fraction(0)
    tied = False
    for number, bar in enumerate(b for b in text.split("|") if b.strip()):
        bar_start = now
        for token in bar.split():
            name, _, length_text = token.partition(":")
            ties_on = length_text.endswith("~")
            length = Fraction(length_text.rstrip("~"))
            pitch = None if name == "r" else note_number(name)
            if tied and notes and notes[-1][0] == pitch:
                p, onset, old = notes[-1]
                notes[-1] = (p, onset, old + length)
            else:
                notes.append((pitch, now, length))
            tied = ties_on
            now += length
        if now - bar_start != BEATS_PER_BAR:
            raise ValueError(f"bar {number + 1} lasts {now - bar_start} beats, not {BEATS_PER_BAR}")
    return [n for n in notes if n[0] is not None]


def _track(name: str, channel: int, program: int | None, text: str, velocity: int) -> mido.MidiTrack:
    track = mido.MidiTrack([mido.MetaMessage("track_name", name=name, time=0)])
    if program is not None:
        track.append(mido.Message("program_change", channel=channel, program=program, time=0))
    events = []
    for pitch, onset, length in parse_notes(text):
        start = round(onset * TICKS_PER_QUARTER)
        # Drums are short hits; pitched notes sound for their whole length minus a small gap.
        end = start + (TICKS_PER_QUARTER // 8 if channel == 9 else max(round(length * TICKS_PER_QUARTER) - 10, 1))
        events.append((start, 1, mido.Message("note_on", channel=channel, note=pitch, velocity=velocity)))
        events.append((end, 0, mido.Message("note_off", channel=channel, note=pitch, velocity=0)))
    now = 0
    for tick, _, msg in sorted(events, key=lambda e: (e[0], e[1])):
        track.append(msg.copy(time=tick - now))
        now = tick
    track.append(mido.MetaMessage("end_of_track", time=0))
    return track


def demo_midi() -> mido.MidiFile:
    """The demo song as an in-memory type-1 MIDI file (conductor, melody, bass, drums)."""
    conductor = mido.MidiTrack(
        [
            mido.MetaMessage("track_name", name=TITLE, time=0),
            mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(BPM), time=0),
            mido.MetaMessage("time_signature", numerator=4, denominator=4, time=0),
            mido.MetaMessage("key_signature", key="D", time=0),
            mido.MetaMessage("end_of_track", time=0),
        ]
    )
    midi = mido.MidiFile(type=1, ticks_per_beat=TICKS_PER_QUARTER)
    midi.tracks.extend(
        [
            conductor,
            _track("Melody (Violin I)", 0, 40, MELODY, 84),
            _track("Bass (Continuo)", 1, 42, BASS, 64),
            _track("Drums", 9, None, PULSE, 48),
        ]
    )
    return midi
