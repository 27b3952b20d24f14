"""The bundled demo song (Bach, Air BWV 1068) the project writes itself."""

from fractions import Fraction

import pytest
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import BASS, MELODY, PULSE, demo_midi, parse_notes
from midi_dancer.planner.music.pitch import note_name, note_number


def test_note_names_round_trip():
    assert note_number("C4") == 60 and note_number("F#5") == 78 and note_number("Bb3") == 58
    assert all(note_number(note_name(n)) == n for n in range(0, 128))


def test_note_lists_fill_whole_bars():
    for text in (MELODY, BASS, PULSE):
        notes = parse_notes(text)
        end = max(onset + length for _, onset, length in notes)
        assert end == 24  # six bars of 4/4


def test_ties_join_notes():
    assert parse_notes("C5:2~ C5:2 |") == [(72, Fraction(0), Fraction(4))]


def test_bar_check_catches_a_wrong_bar():
    with pytest.raises(ValueError, match="bar 1"):
        parse_notes("C5:1 D5:1 E5:1 |")


def test_demo_song_has_melody_bass_and_drums():
    song = song_from_midi(demo_midi(), "demo")
    names = [t.name for t in song.note_tracks]
    assert names == ["Melody (Violin I)", "Bass (Continuo)", "Drums"]
    assert song.duration_s == pytest.approx(24.0, abs=0.05)
    melody = melody_of(song)
    assert melody.track.name == "Melody (Violin I)" and melody.rhythm.track.name == "Drums"
    assert melody.pitch[0] == note_number("F#5") and melody.rhythm_beats[0] == pytest.approx(4.5)
    assert melody.beat_count == 12
