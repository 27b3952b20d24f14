"""Loading songs, and every kind of bad file named in ../shared/midi-notes.md."""

import mido
import pytest
from midi_dancer.planner.music import SongError, load_song, song_from_midi

from tests.helpers import SCALE, conductor, make_midi, note_track


def test_tracks_have_their_statistics(write_midi):
    midi = make_midi(
        conductor(),
        note_track(SCALE, channel=0, name="Flute", program=73),
        note_track([(48, 0, 2), (52, 0, 2), (55, 0, 2)], channel=1, name="Chords", program=0),
        note_track([(36, q, 0.1) for q in range(8)], channel=9, name="Drums"),
    )
    song = load_song(write_midi(midi))
    assert [t.name for t in song.tracks] == ["", "Flute", "Chords", "Drums"]
    flute, chords, drums = song.tracks[1:]
    assert (flute.note_count, flute.pitch_min, flute.pitch_max, flute.program) == (8, 60, 72, 73)
    assert flute.channels == (0,) and not flute.is_drum and flute.polyphony == 0.0
    assert chords.polyphony == pytest.approx(1.0)
    assert drums.is_drum and drums.program is None
    assert flute.pitch_mean == pytest.approx(sum(p for p, _, _ in SCALE) / 8)
    assert song.track("flute") is flute and song.track(3) is drums and song.track("2") is chords


def test_note_on_velocity_zero_ends_a_note():
    track = mido.MidiTrack([
        mido.Message("note_on", note=60, velocity=90, time=0),
        mido.Message("note_on", note=60, velocity=0, time=240),
        mido.Message("note_on", note=62, velocity=90, time=240),
        mido.Message("note_off", note=62, time=480),
    ])
    notes = song_from_midi(make_midi(track, midi_type=0), "t.mid").tracks[0].notes
    assert list(notes.start_tick) == [0, 480] and list(notes.end_tick) == [240, 960]


def test_restruck_and_unreleased_notes_are_closed():
    track = mido.MidiTrack([
        mido.Message("note_on", note=60, velocity=90, time=0),
        mido.Message("note_on", note=60, velocity=90, time=480),  # re-struck: the first ends here
        mido.Message("note_on", note=64, velocity=90, time=0),  # never released
        mido.MetaMessage("end_of_track", time=960),
    ])
    notes = song_from_midi(make_midi(track, midi_type=0), "t.mid").tracks[0].notes
    assert sorted(zip(notes.pitch.tolist(), notes.start_tick.tolist(), notes.end_tick.tolist(), strict=True)) == [
        (60, 0, 480), (60, 480, 1440), (64, 480, 1440)]


def test_type_0_song_loads(write_midi):
    track = conductor()
    for msg in note_track(SCALE):
        track.append(msg)
    song = load_song(write_midi(make_midi(track, midi_type=0)))
    assert song.midi_type == 0 and song.tracks[0].note_count == 8


def test_unknown_track_index_and_name():
    song = song_from_midi(make_midi(conductor(), note_track(SCALE, name="Lead")), "x.mid")
    with pytest.raises(SongError, match=r"x\.mid: no track 7 \(the file has tracks 0–1\)"):
        song.track(7)
    with pytest.raises(SongError, match=r"no track named 'Violin' \(names: 'Lead'\)"):
        song.track("Violin")


def _bad(path, problem: str) -> None:
    with pytest.raises(SongError) as caught:
        load_song(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message
    assert problem in message


GOOD = make_midi(conductor(), note_track(SCALE))


@pytest.fixture
def good_bytes(write_midi):
    return write_midi(GOOD, "good.mid").read_bytes()


def test_missing_file(tmp_path):
    _bad(tmp_path / "nope.mid", "no such file")


def test_directory(tmp_path):
    _bad(tmp_path, "is a directory")


def test_not_a_midi_file(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello, this is text\n")
    _bad(path, "not a readable MIDI file")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.mid"
    path.write_bytes(b"")
    _bad(path, "not a readable MIDI file")


@pytest.mark.parametrize("keep", [10, 20, 30, -5])
def test_truncated_file(tmp_path, good_bytes, keep):
    path = tmp_path / "cut.mid"
    path.write_bytes(good_bytes[:keep])
    _bad(path, "not a readable MIDI file")


def test_corrupted_chunk_tag(tmp_path, good_bytes):
    path = tmp_path / "bad-chunk.mid"
    at = good_bytes.index(b"MTrk")
    path.write_bytes(good_bytes[:at] + b"XXXX" + good_bytes[at + 4:])
    _bad(path, "not a readable MIDI file")


def test_corrupted_event_bytes(tmp_path, good_bytes):
    # Overwrite the second track's events with bytes that are not valid MIDI events.
    at = good_bytes.rindex(b"MTrk") + 8
    data = good_bytes[:at] + bytes([0x00, 0xF4, 0x01]) + good_bytes[at + 3:]
    path = tmp_path / "bad-event.mid"
    path.write_bytes(data)
    _bad(path, "not a readable MIDI file")


def test_type_2_is_rejected(write_midi):
    _bad(write_midi(make_midi(note_track(SCALE), note_track(SCALE), midi_type=2)), "type 2")


def test_smpte_time_division_is_rejected(tmp_path, good_bytes):
    # The header's division field (bytes 12–13) with the top bit set: -25 frames/s, 40 ticks/frame.
    path = tmp_path / "smpte.mid"
    path.write_bytes(good_bytes[:12] + bytes([0xE7, 0x28]) + good_bytes[14:])
    _bad(path, "SMPTE")


def test_no_notes(write_midi):
    _bad(write_midi(make_midi(conductor(), mido.MidiTrack())), "has no notes")


@pytest.mark.parametrize("bpm", [4, 5000])
def test_absurd_tempo(write_midi, bpm):
    _bad(write_midi(make_midi(conductor(tempos=((0, bpm),)), note_track(SCALE))), "absurd tempo")


def test_absurd_length(write_midi):
    far = note_track([(60, 0, 1), (62, 10_000_000, 1)])
    _bad(write_midi(make_midi(conductor(tempos=((0, 20),)), far)), "probably broken")


def test_a_type_0_file_is_split_by_channel_before_track_choice():
    from midi_dancer.planner.music import melody_of, score_tracks

    tune = note_track([(72 + step, float(i), 1.0) for i, step in enumerate((0, 2, 4, 5, 7, 9, 11, 12))],
                      channel=0, program=73)
    chords = note_track([(p, i + 0.5, 0.25) for i in range(8) for p in (48, 52, 55)], channel=1, program=24)
    merged = mido.MidiTrack(mido.merge_tracks([tune, chords]))
    song = song_from_midi(make_midi(merged, midi_type=0), "type0.mid")
    assert [t.name for t in song.note_tracks] == ["channel 1", "channel 2"]
    assert [t.channels for t in song.note_tracks] == [(0,), (1,)]
    assert [t.program for t in song.note_tracks] == [73, 24]
    assert len(score_tracks(song)) == 2
    melody = melody_of(song)
    assert set(melody.pitch[~melody.is_rest]) <= set(range(72, 85))  # no chord tone leaks into the tune
