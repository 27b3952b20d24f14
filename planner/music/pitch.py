"""Note names ↔ MIDI note numbers (scientific pitch notation: C4 = 60, A4 = 69)."""

from __future__ import annotations

_STEPS = {"C": 0, "D": 2, "E": 4, "F": 5, "G": 7, "A": 9, "B": 11}
_NAMES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")


def note_number(name: str) -> int:
    """MIDI note number of a name like C4 (= 60), F#5, Bb3; a plain number is taken as is."""
    if name.isdigit():
        return int(name)
    letter, rest = name[:1].upper(), name[1:]
    shift = 0
    while rest and rest[0] in "#b":
        shift += 1 if rest[0] == "#" else -1
        rest = rest[1:]
    if letter not in _STEPS or not rest.lstrip("-").isdigit():
        raise ValueError(f"bad note name {name!r}")
    return 12 * (int(rest) + 1) + _STEPS[letter] + shift


def note_name(number: int) -> str:
    """Name of a MIDI note number, sharps for black keys: 60 → C4, 66 → F#4."""
    return f"{_NAMES[number % 12]}{number // 12 - 1}"
