import numpy as np
import pytest
from midi_dancer.planner.music import song_from_midi
from midi_dancer.planner.music.timing import MeterMap, TempoMap, TimeSignature

from tests.helpers import SCALE, TPQ, conductor, make_midi, note_track


def test_tempo_map_honours_every_change():
    # 120 bpm for 4 quarters (2 s), then 60 bpm: quarter 6 is at 2 + 2 = 4 s.
    tempo = TempoMap.from_changes(TPQ, [(0, 500_000), (4 * TPQ, 1_000_000)])
    assert tempo.seconds(4 * TPQ) == pytest.approx(2.0)
    assert tempo.seconds(6 * TPQ) == pytest.approx(4.0)
    assert tempo.ticks(4.0) == pytest.approx(6 * TPQ)
    ticks = np.linspace(0, 20 * TPQ, 97)
    assert np.allclose(tempo.ticks(tempo.seconds(ticks)), ticks)
    assert list(tempo.bpm()) == pytest.approx([120.0, 60.0])


def test_tempo_default_is_120_bpm():
    tempo = TempoMap.from_changes(TPQ, [])
    assert tempo.seconds(TPQ) == pytest.approx(0.5)


def test_compound_meter_counts_dotted_quarter_beats():
    six_eight = TimeSignature(0, 6, 8)
    assert six_eight.compound
    assert six_eight.beats_per_bar == 2
    assert six_eight.beat_ticks(TPQ) == pytest.approx(1.5 * TPQ)
    assert not TimeSignature(0, 3, 4).compound


def test_meter_changes_move_bar_starts():
    # Two bars of 4/4 (8 quarters), then 3/4.
    meter = MeterMap.from_signatures(TPQ, [TimeSignature(0, 4, 4), TimeSignature(8 * TPQ, 3, 4)])
    assert meter.beats(8 * TPQ) == pytest.approx(8)
    assert meter.beats(11 * TPQ) == pytest.approx(11)
    assert meter.signature_at(9 * TPQ).numerator == 3


def test_beat_grid_of_a_song_with_tempo_and_meter_changes():
    midi = make_midi(
        conductor(tempos=((0, 120), (8, 60)), signatures=((0, 4, 4), (8, 3, 4))),
        note_track([(60, q, 1.0) for q in range(14)]),
    )
    song = song_from_midi(midi, "t.mid")
    grid = song.grid
    # Beats every 0.5 s for 8 quarters (4 s), then every 1 s.
    assert grid.seconds[:9] == pytest.approx(np.arange(9) * 0.5)
    assert grid.seconds[9:12] == pytest.approx([5.0, 6.0, 7.0])
    # Bars: 0, 2 s (beat 4), 4 s (beat 8, the 3/4 starts), 7 s (beat 11).
    assert list(grid.bar_seconds[:4]) == pytest.approx([0.0, 2.0, 4.0, 7.0])
    assert song.duration_s == pytest.approx(4.0 + 6.0)


def test_six_eight_song_has_two_beats_per_bar():
    midi = make_midi(conductor(signatures=((0, 6, 8),)), note_track([(60, q * 0.5, 0.5) for q in range(12)]))
    song = song_from_midi(midi, "t.mid")
    assert song.duration_beats == pytest.approx(4.0)  # 6 quarters = 4 dotted-quarter beats
    assert np.diff(song.grid.seconds[:3]) == pytest.approx([0.75, 0.75])


def test_scale_at_default_tempo():
    song = song_from_midi(make_midi(note_track(SCALE)), "t.mid")
    assert song.duration_s == pytest.approx(4.0)
    assert song.tracks[0].notes.start_s == pytest.approx(np.arange(8) * 0.5)
