"""Melody extraction (paper-spec §1): skyline, rests, staccato, intensity, isBeat."""

import mido
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from midi_dancer.planner.music import GRID, SongError, melody_of, song_from_midi
from midi_dancer.planner.music.melody import REST_PITCH

from tests.helpers import SCALE, conductor, make_midi, note_track


def song_of(*tracks, tempos=((0, 120),), signatures=((0, 4, 4),)):
    return song_from_midi(make_midi(conductor(tempos, signatures), *tracks), "t.mid")


def test_scale_gives_one_entry_per_note_with_grid_beats():
    melody = melody_of(song_of(note_track(SCALE, velocity=127)), melody=1, rhythm=GRID)
    assert list(melody.pitch) == [p for p, _, _ in SCALE]
    assert melody.rhythm_beats == pytest.approx([1.0] * 8)
    assert melody.intensity == pytest.approx([120.0] * 8)
    assert melody.is_beat.all() and not melody.is_rest.any() and not melody.staccato.any()
    assert melody.onset_s == pytest.approx(np.arange(8) * 0.5)


def test_skyline_keeps_the_highest_note_of_each_chord():
    chords = note_track([(60, 0, 1), (64, 0, 1), (67, 0, 1), (62, 1, 1), (69, 1.01, 1)])
    melody = melody_of(song_of(chords), melody=1, rhythm=GRID)
    assert list(melody.pitch) == [67, 69]


def test_gap_becomes_a_rest_and_short_notes_are_staccato():
    track = note_track([(60, 0, 1), (62, 2, 1), (64, 3, 0.25), (65, 4, 1)])
    melody = melody_of(song_of(track), melody=1, rhythm=GRID)
    assert list(melody.pitch) == [60, REST_PITCH, 62, 64, REST_PITCH, 65]
    assert list(melody.is_rest) == [False, True, False, False, True, False]
    assert melody.rhythm_beats == pytest.approx([1, 1, 1, 0.25, 0.75, 1])
    assert melody.onset_beat == pytest.approx([0, 1, 2, 3, 3.25, 4])
    # Staccato compares the sound with the interval to the next note: 0.25 of 1 beat is cut short,
    # 1 of 2 beats is not (the threshold is "below 50%").
    assert list(melody.staccato) == [False, False, False, True, False, False]
    assert not melody.is_beat[melody.is_rest].any()


def test_staccato_when_the_note_sounds_less_than_half_its_interval():
    track = note_track([(60, 0, 0.2), (62, 0.25, 0.25), (64, 0.5, 0.05), (65, 0.75, 0.25)])
    melody = melody_of(song_of(track), melody=1, rhythm=GRID)
    assert not melody.is_rest.any()  # gaps shorter than a sixteenth are not rests
    assert list(melody.staccato) == [False, False, True, False]


def test_is_beat_from_drum_kick_and_snare_only():
    melody_track = note_track([(72, q * 0.5, 0.5) for q in range(8)], name="Lead")
    drums = note_track([(36, 0, 0.1), (38, 1, 0.1), (42, 0.5, 0.1), (42, 1.5, 0.1), (36, 3.02, 0.1)], channel=9)
    melody = melody_of(song_of(melody_track, drums), melody="Lead")
    assert melody.rhythm.track is not None and melody.rhythm.track.index == 2
    # Hi-hats (42) at 0.5 and 1.5 do not carry the beat; the kick 0.02 beats late is within tolerance.
    assert list(np.flatnonzero(melody.is_beat)) == [0, 2, 6]


def test_is_beat_tolerance_is_in_seconds_and_beats():
    melody_track = note_track([(72, 0, 1), (74, 1, 1), (76, 2, 1)])
    rhythm = note_track([(40, 0.1, 0.5), (40, 1.2, 0.5), (40, 2.0, 0.5)], channel=2)
    # At 120 bpm: 0.1 beats = 50 ms (inside 60 ms), 0.2 beats = 100 ms (outside).
    melody = melody_of(song_of(melody_track, rhythm), melody=1, rhythm=2)
    assert list(melody.is_beat) == [True, False, True]


def test_a_melody_track_without_notes_is_an_error():
    song = song_of(note_track(SCALE), mido.MidiTrack([mido.MetaMessage("track_name", name="Empty")]))
    with pytest.raises(SongError, match="melody track 2 \\('Empty'\\) has no notes"):
        melody_of(song, melody="Empty")
    with pytest.raises(SongError, match="rhythm track 2 .* has no notes"):
        melody_of(song, melody=1, rhythm=2)


def test_automatic_choice_prefers_the_lead_over_bass_and_chords():
    lead = note_track([(72 + (q % 5), q * 0.5, 0.5) for q in range(16)], name="Lead", program=73)
    bass = note_track([(36 + (q % 3), q, 1) for q in range(8)], channel=1, name="Bass", program=33)
    chords = note_track([(p, q * 2, 2) for q in range(4) for p in (60, 64, 67)], channel=2, program=48)
    drums = note_track([(36, q, 0.1) for q in range(8)], channel=9)
    melody = melody_of(song_of(bass, chords, lead, drums))
    assert melody.track.name == "Lead"
    assert melody.rhythm.track is not None and melody.rhythm.track.is_drum


def test_tempo_changes_reach_the_onsets():
    melody = melody_of(song_of(note_track(SCALE), tempos=((0, 120), (4, 60))), melody=1, rhythm=GRID)
    assert melody.onset_s == pytest.approx([0, 0.5, 1, 1.5, 2, 3, 4, 5])
    assert melody.is_beat.all()


notes_strategy = st.lists(
    st.tuples(
        st.integers(min_value=21, max_value=108),  # pitch
        st.integers(min_value=0, max_value=64),  # onset in sixteenths
        st.integers(min_value=0, max_value=16),  # length in sixteenths (0: zero-length note)
        st.integers(min_value=1, max_value=127),  # velocity
    ),
    min_size=1,
    max_size=40,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(notes=notes_strategy, bpm=st.integers(30, 240), drums=st.booleans(), channel=st.sampled_from([0, 5]))
def test_random_songs_keep_the_melody_invariants(tmp_path_factory, notes, bpm, drums, channel):
    assume(drums or any(onset + length > 0 for _, onset, length, _ in notes))  # else the song has no length
    track = mido.MidiTrack()
    events = []
    for pitch, onset, length, velocity in notes:
        events.append((onset * 120, 1, mido.Message("note_on", channel=channel, note=pitch, velocity=velocity)))
        events.append(((onset + length) * 120, 0, mido.Message("note_off", channel=channel, note=pitch)))
    events.sort(key=lambda e: (e[0], e[1]))
    now = 0
    for tick, _, msg in events:
        track.append(msg.copy(time=tick - now))
        now = tick
    tracks = [track]
    if drums:
        tracks.append(note_track([(36, q, 0.1) for q in range(17)], channel=9))
    path = tmp_path_factory.mktemp("random") / "random.mid"
    make_midi(conductor(tempos=((0, bpm),)), *tracks).save(path)
    from midi_dancer.planner.music import load_song

    melody = melody_of(load_song(path), melody=1)
    assert len(melody) >= 1 and melody.note_count >= 1
    assert np.all(np.diff(melody.onset_s) > 0) and np.all(np.diff(melody.onset_beat) > 0)
    assert np.all(melody.rhythm_beats > 0)
    assert not np.any(melody.is_beat & melody.is_rest)
    assert np.all((melody.intensity >= 0) & (melody.intensity <= 120))
    assert np.all(melody.pitch[melody.is_rest] == REST_PITCH)
    assert np.all((melody.pitch[~melody.is_rest] >= 21) & (melody.pitch[~melody.is_rest] <= 108))
    # The entries tile time: each onset plus its rhythm is the next onset.
    assert np.allclose(melody.onset_beat[:-1] + melody.rhythm_beats[:-1], melody.onset_beat[1:])
    assert not melody.is_rest[0] and not melody.is_rest[-1]
