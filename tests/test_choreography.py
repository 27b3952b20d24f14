"""Dancing the whole song: the lead line, the groove, the body on the meter, dynamics, the metrical level,
the left hand's pulse and the breathing rest — measured as the audience sees them (world space)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from midi_dancer.planner.motion import plan_motion, plan_song
from midi_dancer.planner.motion.dynamics import motion_size
from midi_dancer.planner.motion.groove import is_groove
from midi_dancer.planner.motion.meter import accented_beats
from midi_dancer.planner.music import load_song, melody_of, score_tracks, song_from_midi
from midi_dancer.planner.music.lead import lead_line
from midi_dancer.planner.music.texture import song_texture
from midi_dancer.planner.style import Style, preset

from devtools.musicality import bar_figures, coverage, dynamics_midi, world_motion
from devtools.track_truth import available_songs
from tests.helpers import conductor, make_midi, note_track

TUNE = (72, 74, 76, 77, 79, 77, 76, 74)


def tune(bars, beats_per_bar=4, step=0.5, start_bar=0, quarter_per_beat=1.0):
    """A stepwise tune of `step`-quarter notes over `bars` bars from `start_bar`."""
    out, q = [], start_bar * beats_per_bar * quarter_per_beat
    end = (start_bar + bars) * beats_per_bar * quarter_per_beat
    i = 0
    while q < end - 1e-9:
        out.append((TUNE[i % len(TUNE)], q, step * 0.9))
        q += step
        i += 1
    return out


def bass(bars, beats_per_bar=4, start_bar=0, quarter_per_beat=1.0):
    """One bass note a beat."""
    beat = quarter_per_beat
    return [(36 + (b % 5), (start_bar * beats_per_bar + b) * beat, 0.9 * beat) for b in range(bars * beats_per_bar)]


def song_of(*tracks, signatures=((0, 4, 4),), bpm=100.0):
    return song_from_midi(make_midi(conductor(((0, bpm),), signatures), *tracks), "test song")


def figures(song, style=None):
    plan = plan_song(song, style or Style())
    texture = song_texture(song)
    motion = world_motion(plan, texture.duration_s)
    return plan, texture, motion


# ---- the lead line ---------------------------------------------------------------------------------
def test_the_tune_passes_between_tracks_and_a_one_bar_fill_does_not_take_it():
    flute = note_track(tune(8) + tune(1, start_bar=12), channel=0, name="Melody 1", program=73)
    violin = note_track(tune(8, start_bar=8) + tune(1, start_bar=3), channel=1, name="Melody 2", program=40)
    song = song_of(flute, violin, note_track(bass(16), channel=2, name="Bass", program=33))
    spans = lead_line(song, score_tracks(song))
    led = [(s.start_bar, s.stop_bar, s.track.name if s.track else None) for s in spans if s.stop_bar > s.start_bar]
    assert led[:2] == [(0, 8, "Melody 1"), (8, 16, "Melody 2")]  # no flicker in bars 4 and 13
    melody = melody_of(song)
    onsets = melody.onset_s[~melody.is_rest]
    assert onsets.max() > song.grid.bar_seconds[8]  # the second half is danced to the violin


def test_a_fixed_melody_track_leads_wherever_it_plays():
    flute = note_track(tune(4), channel=0, name="Melody 1", program=73)
    violin = note_track(tune(4, start_bar=4), channel=1, name="Melody 2", program=40)
    song = song_of(flute, violin)
    spans = lead_line(song, score_tracks(song), song.track("Melody 2"))
    assert {s.track.name for s in spans if s.track} == {"Melody 2"}
    assert melody_of(song, "Melody 2").voice.max() == song.track("Melody 2").index


def test_one_track_throughout_when_switching_is_off():
    flute = note_track(tune(4), channel=0, name="Melody 1", program=73)
    violin = note_track(tune(4, start_bar=4), channel=1, name="Melody 2", program=40)
    song = song_of(flute, violin)
    assert melody_of(song, switch_bars=0).lead == ()
    assert len(set(melody_of(song).voice[melody_of(song).voice >= 0])) == 2


# ---- the whole song danced -------------------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(intro=st.integers(0, 4), verse=st.integers(2, 6), interlude=st.integers(0, 4), bpm=st.floats(60, 200),
       meter=st.sampled_from([(4, 4), (3, 4), (2, 4), (6, 8)]))
def test_every_sounding_bar_moves_and_the_plan_lasts_the_song(intro, verse, interlude, bpm, meter):
    num, den = meter
    per_bar = num // 3 if num % 3 == 0 and den == 8 else num
    quarter_per_beat = 1.5 if den == 8 else 4.0 / den
    bars = intro + verse + interlude + verse
    melody_notes = tune(verse, per_bar, 0.5, intro, quarter_per_beat) + tune(
        verse, per_bar, 0.5, intro + verse + interlude, quarter_per_beat)
    song = song_of(note_track(melody_notes, channel=0, name="Flute", program=73),
                   note_track(bass(bars, per_bar, 0, quarter_per_beat), channel=1, name="Bass", program=33),
                   signatures=((0, num, den),), bpm=bpm)
    plan, texture, motion = figures(song)
    assert plan.duration_s >= song.duration_s - 1e-9
    assert coverage(motion, texture) == 1.0
    bars_moved = bar_figures(motion, texture)
    assert bars_moved["body_bars"] == 1.0
    assert bars_moved["left_bars"] >= 0.9


def test_the_groove_fills_the_intro_and_only_silence_rests():
    # Two bars of bass alone, four of tune over bass, two bars (4.8 s) of silence, four bars of tune again.
    melody = note_track(tune(4, start_bar=2) + tune(4, start_bar=8), channel=0, name="Flute", program=73)
    low = note_track(bass(6) + bass(4, start_bar=8), channel=1, name="Bass", program=33)
    song = song_of(melody, low)
    plan, texture, motion = figures(song)
    groove = is_groove(plan.melody)
    bar = song.grid.bar_seconds
    assert np.all(plan.melody.onset_s[groove] < bar[2])  # the intro is danced to the bass ...
    assert groove[plan.melody.onset_s < bar[2] - 1e-9].all()  # ... from its first beat
    s = motion.speeds
    beat = 60 / 100
    silent = (motion.t > bar[6] + 0.5) & (motion.t < bar[8] - beat)  # (the body prepares a beat ahead)
    # In the silence: no beat, no sway, no nod — a breath (slow, small) is the only motion.
    frames = plan.sample(motion.t[silent])
    assert np.abs(frames.waist_lean).max() < 0.5 and np.abs(frames.head_pitch).max() < 0.5
    assert s["right"][silent].max() < 20 and np.ptp(motion.right[silent][:, 1]) > 4
    playing = (motion.t > bar[3]) & (motion.t < bar[5])
    assert s["right"][playing].mean() > 100


def test_real_silence_keeps_the_paper_still():
    song = song_of(note_track(tune(2), channel=0, name="Flute", program=73),
                   note_track(bass(4), channel=1, name="Bass", program=33))
    plan = plan_song(song, preset("paper-a"))
    assert not is_groove(plan.melody).any()  # the paper dances the melody only
    assert plan.melody.onset_s[-1] < song.grid.bar_seconds[2]


# ---- the body on the meter -------------------------------------------------------------------------
@pytest.mark.parametrize("meter, per_bar", [((3, 4), 3), ((6, 8), 2), ((4, 4), 4), ((12, 8), 4)])
def test_the_waist_leans_to_alternate_sides_on_downbeats_and_the_head_nods_hardest_there(meter, per_bar):
    num, den = meter
    qpb = 1.5 if den == 8 else 1.0
    song = song_of(note_track(tune(8, per_bar, 0.5, 0, qpb), channel=0, name="Flute", program=73),
                   note_track(bass(8, per_bar, 0, qpb), channel=1, name="Bass", program=33),
                   signatures=((0, num, den),), bpm=90)
    style = Style(dynamics=0.0, motif=0.0)  # (a repeated tune leans as it first did: see the motif tests)
    plan = plan_song(song, style)
    downbeats = song.grid.bar_seconds[:8]
    lean = plan.sample(downbeats).waist_lean
    assert np.abs(lean) == pytest.approx(style.swing)
    assert np.all(np.sign(lean[1:]) == -np.sign(lean[:-1]))
    beats = song.grid.seconds[: 8 * per_bar]
    nod = plan.sample(beats).head_pitch
    assert nod[::per_bar] == pytest.approx(style.nod)
    assert np.all(np.delete(nod, np.s_[::per_bar]) < style.nod - 1)
    # Held at each beat: the waist does not turn through the accent.
    eps = 1e-3
    turning = np.abs(plan.sample(beats + eps).waist_lean - plan.sample(beats - eps).waist_lean) / (2 * eps)
    assert turning.max() < 1.0


def test_tempo_changes_move_the_body_with_the_beats():
    track = note_track(tune(8), channel=0, name="Flute", program=73)
    midi = make_midi(conductor(((0, 80), (16, 140)), ((0, 4, 4),)), track,
                     note_track(bass(8), channel=1, name="Bass", program=33))
    song = song_from_midi(midi, "tempo change")
    plan = plan_song(song, Style(dynamics=0.0))
    downbeats = song.grid.bar_seconds[:8]
    assert np.abs(plan.sample(downbeats).head_pitch) == pytest.approx(Style().nod)


def test_the_paper_presets_sway_on_long_beat_notes_only():
    song = song_of(note_track(tune(4, step=0.5), channel=0, name="Flute", program=73))
    frames = plan_song(song, preset("paper-a")).sample(np.linspace(0, song.duration_s, 500))
    assert not np.any(frames.waist_lean) and not np.any(frames.head_pitch)  # no note of ≥ 1 beat


# ---- the metrical level ------------------------------------------------------------------------------
def test_fast_beats_are_accented_every_second_beat_or_every_bar():
    fast = song_of(note_track(tune(8, step=0.5), channel=0, name="Flute", program=73), bpm=240)  # 0.25 s beats
    texture = song_texture(fast)
    every_second = accented_beats(texture, 0.3)
    assert np.array_equal(np.flatnonzero(every_second[:8]), [0, 2, 4, 6])
    assert np.array_equal(np.flatnonzero(accented_beats(texture, 0.6)[:8]), [0, 4])
    assert accented_beats(texture, 0.2).all()
    plan = plan_song(fast, Style(min_accent_s=0.3))
    beat_of = texture.beat_at(plan.beat_times + 1e-6)
    assert np.all(texture.in_bar[beat_of] % 2 == 0)
    everything = plan_song(fast, Style(min_accent_s=0.0))
    assert len(everything.beat_times) > 1.5 * len(plan.beat_times)


def test_fewer_accents_ask_less_speed_of_the_arm():
    fast = song_of(note_track(tune(8, step=0.5), channel=0, name="Flute", program=73), bpm=240)
    t = np.linspace(0, fast.duration_s, 8000)

    def peak_speed(style):
        right = plan_song(fast, style).sample(t).right
        return np.percentile(np.linalg.norm(np.diff(right, axis=0), axis=1) / (t[1] - t[0]), 95)

    assert peak_speed(Style(min_accent_s=0.6)) < 0.9 * peak_speed(Style(min_accent_s=0.0))


# ---- dynamics --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["velocity", "expression"])
def test_loud_bars_move_more_than_quiet_ones(kind):
    song = song_from_midi(dynamics_midi(kind), kind)
    plan, texture, motion = figures(song)
    assert bar_figures(motion, texture)["loudness_r"] > 0.8
    size = motion_size(plan.melody, texture, Style())
    energy = texture.energy_at(plan.melody.onset_s)
    lead = ~is_groove(plan.melody) & ~plan.melody.is_rest
    order = np.argsort(energy[lead])
    assert np.all(np.diff(size[lead][order]) >= -1e-12)  # the size never falls as the energy rises


def test_no_dynamics_is_one_size():
    song = song_from_midi(dynamics_midi("velocity"), "swell")
    plan = plan_song(song, Style(dynamics=0.0))
    lead = ~is_groove(plan.melody)
    assert motion_size(plan.melody, song_texture(song), Style(dynamics=0.0))[lead] == pytest.approx(1.0)


# ---- the left hand ---------------------------------------------------------------------------------
def test_the_left_hand_pulses_on_strong_beats_when_the_tune_has_no_long_or_staccato_notes():
    song = song_of(note_track([(p, q, 0.5) for p, q, _ in tune(4, step=0.5)], channel=0, name="Flute",
                              program=73))  # legato eighths: no long note, no staccato
    style = Style(dynamics=0.0, settle=0.0)  # (the tune's last note ends a phrase: it would open the hand)
    plan = plan_song(song, style)
    rest = np.array(style.left_rest)
    strong = song.grid.seconds[:16][np.isin(np.arange(16) % 4, (0, 2))]
    assert plan.left.sample(strong) == pytest.approx(np.tile(rest, (len(strong), 1)))
    lifted = plan.left.sample(strong + 60 / 100)[:, 1] - rest[1]  # halfway to the next strong beat
    assert lifted == pytest.approx(np.tile([1.0, 0.6], 4) * style.left_pulse)
    assert not np.any(plan_song(song, preset("paper-a")).left.sample(strong + 0.3)[:, 1] - rest[1])


# ---- real songs --------------------------------------------------------------------------------------
SONGS = available_songs()


@pytest.mark.skipif(not SONGS, reason="no real songs on this machine (../shared/midi, openttd-openmsx)")
@pytest.mark.parametrize("path", SONGS[::4], ids=lambda p: p.name)
def test_real_songs_are_danced_from_start_to_end(path):
    song = load_song(path)
    plan, texture, motion = figures(song)
    assert plan.duration_s >= song.duration_s - 1e-9
    assert coverage(motion, texture) >= 0.95
    assert bar_figures(motion, texture)["body_bars"] >= 0.9


def test_a_rig_with_slow_arms_gets_fewer_accents():
    import dataclasses

    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.rig.retarget import accent_interval_s, style_for_rig

    rig = load_rig("upper-body-8")
    quick = accent_interval_s(rig, Style())
    assert 0.05 < quick < Style().min_accent_s  # the default rig makes a stop at every 0.3-s beat
    slow = dataclasses.replace(rig, joints=tuple(dataclasses.replace(j, max_acceleration_dps2=200.0)
                                                 for j in rig.joints))
    assert accent_interval_s(slow, Style()) == pytest.approx(quick * np.sqrt(2400 / 200))
    assert style_for_rig(Style(), slow).min_accent_s == pytest.approx(accent_interval_s(slow, Style()))
    assert style_for_rig(Style(), rig).min_accent_s == Style().min_accent_s
    assert style_for_rig(preset("paper-a"), slow) == preset("paper-a")  # the paper accents every beat


# ---- readability: register, accents in world space, motifs, phrases -------------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 60), bpm=st.floats(50, 200))
def test_higher_notes_sit_higher_across_segments(seed, n, bpm):
    from devtools.melodies import random_melody

    melody = random_melody(np.random.default_rng(seed), n, bpm=bpm)
    melody = melody.__class__(**{**melody.__dict__, "intensity": np.where(melody.is_rest, 0.0, 100.0)})
    style = Style(dynamics=0.0, motif=0.0, settle=0.0, groove=0.0, breath=0.0)
    plan = plan_motion(melody, style)
    notes = ~plan.melody.is_rest
    y, pitch = plan.keys.positions[notes, 1], plan.melody.pitch[notes]
    low, high = style.reach_y
    inside = (y > low + 1e-6) & (y < high - 1e-6)
    for a in np.flatnonzero(inside):
        higher = inside & (pitch > pitch[a])
        assert np.all(y[higher] > y[a] - 1e-9)  # the order of pitches is the order of heights, song-wide


def test_every_beat_is_a_stop_of_the_wrist_in_world_space():
    from devtools.musicality import readability

    song = song_of(note_track(tune(8, step=0.5), channel=0, name="Flute", program=73),
                   note_track(bass(8), channel=1, name="Bass", program=33))
    plan, texture, motion = figures(song)
    figures_ = readability(plan, texture, motion)
    assert figures_["beat_valleys"] == 1.0
    assert figures_["hold_ms"] >= 0.1 * 0.6 * 1000 * 0.5  # a hold of about hold_beats (0.12 of a 0.6-s beat)
    assert figures_["false_accents"] <= figures_["chance"]
    paper = readability(plan_song(song, preset("paper-a")), texture)
    assert paper["hold_ms"] < figures_["hold_ms"]


def test_a_repeated_motif_draws_the_same_shape(monkeypatch):
    import midi_dancer.planner.motion.right_hand as right_hand

    motif = [72, 74, 76, 79, 77, 74, 72, 71]
    notes = [(p + shift, 4 * bar + 0.5 * k, 0.45) for bar, shift in ((0, 0), (2, 0), (4, 5), (6, 0))
             for k, p in enumerate(motif)]  # heard four times (once a fourth up), with a bar of rest between
    notes += [(60 + k, 4 * bar + 2 + 0.5 * k, 0.45) for bar in (1, 3, 5, 7) for k in range(4)]  # other fill
    song = song_of(note_track(notes, channel=0, name="Flute", program=73), note_track(bass(8), channel=1,
                                                                                       name="Bass", program=33))
    limited = plan_song(song, Style(dynamics=0.0)).keys.positions  # (the default: no leap of the arm)
    drawn = plan_song(song, Style(dynamics=0.0, motif=0.0)).keys.positions
    assert np.abs(limited - drawn).max() <= right_hand.MOTIF_MAX_MOVE * Style().x_available + 1e-6
    monkeypatch.setattr(right_hand, "MOTIF_MAX_MOVE", 10.0)  # every repeat redrawn
    monkeypatch.setattr(right_hand, "MOTIF_MAX_SPEEDUP", 100.0)
    plan = plan_song(song, Style(dynamics=0.0))
    m, keys = plan.melody, plan.keys.positions
    starts = [int(np.flatnonzero(np.isclose(m.onset_beat, 4 * bar) & ~m.is_rest)[0]) for bar in (0, 2, 4, 6)]
    shapes = [keys[s : s + 8] - keys[s : s + 8].mean(axis=0) for s in starts]
    for shape in shapes[1:]:
        mirrored = shape * [-1, 1, 1]
        assert min(np.abs(shape - shapes[0]).max(), np.abs(mirrored - shapes[0]).max()) < 1e-6
    without = plan_song(song, Style(dynamics=0.0, motif=0.0)).keys.positions
    plain = [without[s : s + 8] - without[s : s + 8].mean(axis=0) for s in starts]
    assert max(min(np.abs(p - plain[0]).max(), np.abs(p * [-1, 1, 1] - plain[0]).max()) for p in plain[1:]) > 5


def test_a_phrase_end_opens_the_hands_and_calms_the_body():
    from midi_dancer.planner.music.phrase import phrase_ends

    phrase = [(p, q, 0.45) for p, q, _ in tune(3)]  # three bars of quavers, then two beats of rest, twice
    later = [(p, q + 14, d) for p, q, d in phrase]
    song = song_of(note_track(phrase + later, channel=0, name="Flute", program=73),
                   note_track(bass(8), channel=1, name="Bass", program=33))
    style = Style(dynamics=0.0, motif=0.0)
    plan = plan_song(song, style)
    m = plan.melody
    ends = phrase_ends(m)
    last = int(np.flatnonzero(~m.is_rest & (m.onset_beat < 12))[-1])
    assert ends[last] and m.is_rest[last + 1]
    opened = plan.keys.positions[last + 1] - plan.keys.positions[last]
    assert opened == pytest.approx([-style.settle, -style.settle / 2, 0])
    beat = 60 / 100
    rest = plan.sample(np.linspace(12 * beat, 14 * beat, 50))
    playing = plan.sample(np.linspace(4 * beat, 8 * beat, 50))
    assert np.ptp(rest.waist_lean) < 0.5 * np.ptp(playing.waist_lean)
    assert np.max(rest.left[:, 0]) > style.left_rest[0] + 0.5 * style.stretch  # the left hand opens
    assert not phrase_ends(m)[np.flatnonzero(~m.is_rest)[:5]].any()  # inside a phrase: no end
