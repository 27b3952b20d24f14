"""Incoming MIDI notes, timestamped on arrival, split into melody and rhythm.

Split rules (`Split`): drums on channel 10 are rhythm; then either by channel (melody channels) or by
key (notes at or above `split_key` are melody). A note-on with velocity 0 is a note-off; the sustain
pedal (CC 64 ≥ 64) holds released notes until it lifts; All Notes Off (CC 123) / All Sound Off (CC 120)
end every note; a note held longer than `stuck_s` is ended (a lost note-off must not hold the arm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mido

from .song import BEAT_CARRYING_DRUMS

DRUM_CHANNEL = 9
SUSTAIN, ALL_SOUND_OFF, ALL_NOTES_OFF = 64, 120, 123


@dataclass(frozen=True)
class Split:
    melody_channels: tuple[int, ...] | None = None  # None: split by key
    split_key: int = 60  # C4: notes at or above are melody
    drums_are_rhythm: bool = True

    def role(self, message: mido.Message) -> str:
        if self.drums_are_rhythm and message.channel == DRUM_CHANNEL:
            return "rhythm"
        if self.melody_channels is not None:
            return "melody" if message.channel in self.melody_channels else "rhythm"
        return "melody" if message.note >= self.split_key else "rhythm"


@dataclass(frozen=True)
class LiveNote:
    role: str  # "melody" or "rhythm"
    channel: int
    pitch: int
    velocity: int
    start_s: float
    end_s: float | None = None  # None while sounding

    @property
    def beat_strength(self) -> int:
        """How well the note carries the beat: 2 a kick or snare, 1 another rhythm note, 0 melody."""
        if self.channel == DRUM_CHANNEL and self.pitch in BEAT_CARRYING_DRUMS:
            return 2
        return 1 if self.role == "rhythm" else 0


@dataclass
class NoteTracker:
    split: Split = field(default_factory=Split)
    stuck_s: float = 8.0
    notes: list[LiveNote] = field(default_factory=list)  # every note, in onset order
    melody: list[int] = field(default_factory=list)  # indexes (into notes) of the melody notes, in order
    drums: list[int] = field(default_factory=list)  # ... of the rhythm notes on the drum channel
    _sounding: dict[tuple[int, int], int] = field(default_factory=dict)  # (channel, pitch) → index
    _sustain: dict[int, bool] = field(default_factory=dict)
    _held: dict[int, set[int]] = field(default_factory=dict)  # channel → indexes held by the pedal

    def feed(self, message: mido.Message, now_s: float) -> LiveNote | None:
        """Take one message that arrived at now_s; returns the note it started, if any."""
        self.expire(now_s)
        if message.type == "note_on" and message.velocity > 0:
            key = (message.channel, message.note)
            if key in self._sounding:  # struck again: the old one ends here
                self._end(self._sounding.pop(key), now_s)
            note = LiveNote(self.split.role(message), message.channel, message.note, message.velocity, now_s)
            self.notes.append(note)
            index = len(self.notes) - 1
            self._sounding[key] = index
            if note.role == "melody":
                self.melody.append(index)
            elif note.channel == DRUM_CHANNEL:
                self.drums.append(index)
            return note
        if message.type in ("note_off", "note_on"):
            index = self._sounding.pop((message.channel, message.note), None)
            if index is not None:
                if self._sustain.get(message.channel):
                    self._held.setdefault(message.channel, set()).add(index)
                else:
                    self._end(index, now_s)
        elif message.type == "control_change":
            if message.control == SUSTAIN:
                down = message.value >= 64
                self._sustain[message.channel] = down
                if not down:
                    for index in self._held.pop(message.channel, set()):
                        self._end(index, now_s)
            elif message.control in (ALL_NOTES_OFF, ALL_SOUND_OFF):
                self.all_off(now_s, message.channel)
        return None

    def all_off(self, now_s: float, channel: int | None = None) -> None:
        for key in [k for k in self._sounding if channel is None or k[0] == channel]:
            self._end(self._sounding.pop(key), now_s)
        for ch in [c for c in self._held if channel is None or c == channel]:
            for index in self._held.pop(ch):
                self._end(index, now_s)

    def expire(self, now_s: float) -> None:
        """End notes held longer than stuck_s (their note-off was lost)."""
        for key, index in list(self._sounding.items()):
            if now_s - self.notes[index].start_s > self.stuck_s:
                del self._sounding[key]
                self._end(index, self.notes[index].start_s + self.stuck_s)

    def _end(self, index: int, end_s: float) -> None:
        note = self.notes[index]
        if note.end_s is None:
            self.notes[index] = LiveNote(note.role, note.channel, note.pitch, note.velocity, note.start_s, end_s)

    def sounding(self) -> list[LiveNote]:
        """The notes sounding now (struck, or held by the pedal), in onset order."""
        held = {i for indexes in self._held.values() for i in indexes}
        return [self.notes[i] for i in sorted(set(self._sounding.values()) | held) if self.notes[i].end_s is None]
