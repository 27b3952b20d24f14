"""Live input pieces: note tracking and MIDI clock tempo, driven by scripted messages and a fake clock."""

import mido
import numpy as np
import pytest
from midi_dancer.planner.music.live_notes import NoteTracker, Split
from midi_dancer.robot.midi.clock import CLOCKS_PER_QUARTER, ClockTracker


def on(note, channel=0, velocity=90):
    return mido.Message("note_on", note=note, channel=channel, velocity=velocity)


def off(note, channel=0):
    return mido.Message("note_off", note=note, channel=channel)


def test_split_by_key_and_drums():
    tracker = NoteTracker(Split(split_key=60))
    roles = [tracker.feed(m, t).role for t, m in enumerate([on(72), on(48), on(36, channel=9)])]
    assert roles == ["melody", "rhythm", "rhythm"]
    by_channel = NoteTracker(Split(melody_channels=(1,)))
    assert by_channel.feed(on(40, channel=1), 0.0).role == "melody"


def test_note_off_velocity_zero_sustain_and_all_notes_off():
    tracker = NoteTracker()
    tracker.feed(on(72), 0.0)
    tracker.feed(on(72, velocity=0), 0.5)  # velocity 0 = note off
    assert tracker.notes[0].end_s == 0.5
    tracker.feed(mido.Message("control_change", control=64, value=127), 1.0)
    tracker.feed(on(74), 1.0)
    tracker.feed(off(74), 1.2)
    assert tracker.notes[1].end_s is None  # held by the pedal
    tracker.feed(mido.Message("control_change", control=64, value=0), 1.8)
    assert tracker.notes[1].end_s == 1.8
    tracker.feed(on(76), 2.0)
    tracker.feed(on(77), 2.0)
    tracker.feed(mido.Message("control_change", control=123, value=0), 2.5)
    assert not tracker.sounding()


def test_stuck_notes_end_and_restrikes_close_the_old_note():
    tracker = NoteTracker(stuck_s=4.0)
    tracker.feed(on(60), 0.0)
    tracker.feed(on(60), 1.0)  # struck again without a note-off
    assert tracker.notes[0].end_s == 1.0
    tracker.expire(10.0)
    assert tracker.notes[1].end_s == pytest.approx(5.0)


def test_clock_tempo_is_fitted_through_jitter():
    rng = np.random.default_rng(2)
    clock = ClockTracker()
    clock.feed("start", 0.0)
    period = 60.0 / 120 / CLOCKS_PER_QUARTER
    for k in range(96):
        clock.feed("clock", 1.0 + k * period + rng.normal(0, 0.001))  # 1 ms jitter
    assert clock.bpm == pytest.approx(120, abs=1.0)  # single intervals would swing ±8 BPM
    # Beat 1 was the first clock (t = 1.0); the fitted grid predicts beat 8 at 1.0 + 8 · 0.5 s.
    assert clock.time_of_beat(8) == pytest.approx(5.0, abs=0.005)
    assert clock.beat_at(3.0) == pytest.approx(4.0, abs=0.02)


def test_stop_continue_and_song_position():
    clock = ClockTracker()
    clock.feed("start", 0.0)
    for k in range(24):
        clock.feed("clock", k * 0.02)
    clock.feed("stop", 0.5)
    clock.feed("clock", 0.6)  # ignored while stopped
    assert clock._count == 24
    clock.feed("songpos", 1.0, song_position_16ths=16)  # bar 2 in 4/4: quarter 4
    clock.feed("continue", 1.0)
    for k in range(5):
        clock.feed("clock", 1.0 + k * 0.02)
    assert clock.beat_at(1.0) == pytest.approx(4.0, abs=0.01)


def test_a_lost_clock_does_not_slow_the_tempo_or_shift_the_beat():
    tracker = ClockTracker()
    tracker.feed("start", 0.0)
    period = 0.5 / CLOCKS_PER_QUARTER  # 120 BPM
    for k in range(96):
        if k in (30, 61, 62):  # three clocks never arrive
            continue
        tracker.feed("clock", k * period)
    assert tracker.bpm == pytest.approx(120.0, rel=1e-6)
    assert tracker.beat_at(2.0) == pytest.approx(4.0, abs=1e-6)


def test_clocks_that_all_arrive_at_once_do_not_crash_the_tracker():
    # Found beside busy processes: a burst of clocks with one arrival time made the median interval 0 and
    # the live loop died of a ZeroDivisionError (exit 1, torque dropped at once).
    tracker = ClockTracker()
    tracker.feed("start", 0.0)
    for _ in range(40):
        tracker.feed("clock", 1.0)
    tracker.feed("clock", 1.02)
    assert tracker.bpm is None or tracker.bpm > 0


def test_late_clocks_in_a_burst_are_not_taken_for_lost_ones():
    tracker = ClockTracker()
    tracker.feed("start", 0.0)
    period = 0.5 / CLOCKS_PER_QUARTER  # 120 BPM
    for k in range(96):
        late = k in (30, 31) or k in (60, 61, 62)  # held up, then delivered with the next one
        tracker.feed("clock", (32 if k in (30, 31) else 63 if late else k) * period)
    # The late clocks' own times still jitter the fit a little; counted as lost, the bar would be 5
    # clocks ahead (a fifth of a beat) and the tempo 8 % fast.
    assert tracker.bpm == pytest.approx(120.0, rel=0.01)
    assert tracker.beat_at(2.0) == pytest.approx(4.0, abs=0.02)
