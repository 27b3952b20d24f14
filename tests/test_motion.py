"""Motion planning: properties that must hold for any melody and any valid style."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.motion.easing import Easing
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.style import PAPER_ONLY, Style, preset

from devtools.melodies import REST, melody_from, random_melody

EPS = 1e-7  # seconds: "just before / just after" a key


def paper_core(**changes) -> Style:
    """The default style's parameters with the choreography beyond the paper switched off."""
    return Style(**{**PAPER_ONLY, **changes})


def demo_melody():
    return melody_of(song_from_midi(demo_midi(), "demo"))


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def travelled(curves, t0: float, t1: float) -> float:
    """Path length (mm) covered between two times, from dense samples."""
    points = curves.sample(np.linspace(t0, t1, 200))
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def check_plan_properties(melody, style: Style) -> None:
    source, plan = melody, plan_motion(melody, style)
    melody = plan.melody  # what the right hand danced (with any groove entries)
    keys = plan.keys
    times = keys.times_s

    # The wrist is exactly at each key at its onset.
    assert np.allclose(plan.right.sample(times), keys.positions, atol=1e-6)

    # Continuous everywhere: no jump across any key (curve boundary).
    inner = times[1:-1]
    if len(inner):
        jump = np.linalg.norm(plan.right.sample(inner + EPS) - plan.right.sample(inner - EPS), axis=1)
        assert jump.max() < 1e-2

    # Inside the reach area at all times (dense samples).
    t = np.linspace(0, plan.duration_s, 4000)
    frames = plan.sample(t)
    (x0, x1), (y0, y1) = style.reach_x, style.reach_y
    assert np.all((frames.right[:, 0] >= x0 - 1e-6) & (frames.right[:, 0] <= x1 + 1e-6))
    assert np.all((frames.right[:, 1] >= y0 - 1e-6) & (frames.right[:, 1] <= y1 + 1e-6))
    assert np.allclose(frames.right[:, 2], style.plane_z)

    # Tangent-continuous through non-beat keys: incoming and outgoing handles are colinear.
    handle_in = keys.positions - keys.incoming
    handle_out = keys.outgoing - keys.positions
    long_enough = (np.linalg.norm(handle_in, axis=1) > 1e-6) & (np.linalg.norm(handle_out, axis=1) > 1e-6)
    smooth = np.flatnonzero(~keys.is_beat & long_enough)
    smooth = smooth[(smooth > 0) & (smooth < len(times) - 1)]
    if len(smooth):
        cos = np.sum(unit(handle_in[smooth]) * unit(handle_out[smooth]), axis=1)
        assert cos.min() > 1 - 1e-9

    # Beat keys: arrive at speed, then the pause (zero speed leaving the key), and the direction turns.
    # Speeds are averaged over 0.2 % of a curve's time, the scale at which the arc-length table is exact.
    lengths = plan.right.lengths
    durations = np.diff(times)
    for i in np.flatnonzero(keys.is_beat):
        if 0 < i < len(times) - 1 and lengths[i] > 1e-3:
            window = 0.002 * durations[i]
            moved = travelled(plan.right, times[i], times[i] + window)
            assert moved / window < 0.02 * lengths[i] / durations[i]
        if i > 0 and lengths[i - 1] > 1e-3:
            window = 0.002 * durations[i - 1]
            moved = travelled(plan.right, times[i] - window, times[i])
            assert moved / window > 0.9 * lengths[i - 1] / durations[i - 1]
        # The turn: incoming (−(1−w)·L2, −w·L1') and outgoing (−(1−w)·L2, +w·L1') directions, so the
        # direction turns by 2·atan(w·L1' / ((1−w)·L2)) (180° when L2 = 0).
        w = melody.intensity[i] / 120
        l1 = style.l1 * min(melody.rhythm_beats[i - 1] if i else 0, style.l1_max_beats)
        if 0 < i < len(times) - 1 and w * l1 > 1e-3 and style.reflectance > 0 and long_enough[i]:
            turn = np.arccos(np.clip(np.dot(unit(handle_in[i]), unit(handle_out[i])), -1, 1))
            assert turn == pytest.approx(2 * np.arctan2(w * l1, (1 - w) * style.l2), abs=1e-6)

    # Waist and head: continuous and within ±swing, ±nod.
    assert np.all(np.abs(frames.waist_lean) + np.abs(frames.waist_yaw) <= style.swing + 1e-9)
    assert np.all(np.abs(frames.head_pitch) <= style.nod + 1e-9)
    for channel in (plan.waist, plan.head):
        inner_keys = channel.t0[1:]
        if len(inner_keys):
            jump = np.abs(channel.sample(inner_keys + EPS) - channel.sample(inner_keys - EPS))
            assert jump.max() < 1e-4
    left_keys = plan.left.t0[1:]
    if len(left_keys):
        jump = np.linalg.norm(plan.left.sample(left_keys + EPS) - plan.left.sample(left_keys - EPS), axis=1)
        assert jump.max() < 1e-2

    # Deterministic.
    again = plan_motion(source, style).sample(t)
    assert np.array_equal(again.right, frames.right) and np.array_equal(again.waist_yaw, frames.waist_yaw)


@pytest.mark.parametrize("name", ["default", "paper-a", "paper-b"])
def test_properties_on_the_demo_song(name):
    check_plan_properties(demo_melody(), preset(name))


styles = st.builds(
    lambda y_scale, smooth, reflectance, l1, l2, swing, nod, x_available, v: Style(
        y_scale=y_scale, smooth=smooth, reflectance=reflectance, l1=l1, l2=l2, swing=swing, nod=nod,
        x_available=x_available, v=v),
    y_scale=st.floats(0, 60), smooth=st.floats(0, 400), reflectance=st.floats(0, 100), l1=st.floats(0, 300),
    l2=st.floats(0, 300), swing=st.floats(0, 45), nod=st.floats(0, 45), x_available=st.floats(20, 520),
    v=st.floats(0.25, 16),
)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), style=styles, bpm=st.floats(40, 240))
def test_properties_on_random_melodies_and_styles(seed, n, style, bpm):
    check_plan_properties(random_melody(np.random.default_rng(seed), n, bpm=bpm), style)


def test_keys_follow_the_spec_equations():
    # One segment of 4 notes, 1 beat each: x sweeps x_available linearly, y = (pitch − mean) · Y_scale.
    melody = melody_from([60, 64, 67, 72], [1, 1, 1, 1], [1, 0, 0, 1])
    style = paper_core(y_scale=5.0, max_segment_notes=0, max_segment_beats=0, v=4)
    plan = plan_motion(melody, style)
    assert len(plan.segmentation) == 1
    x = plan.keys.positions[:, 0]
    left_end = style.sweep_centre[0] - style.x_available / 2
    assert x == pytest.approx(left_end + style.x_available * np.array([0, 0.25, 0.5, 0.75]))
    mean = np.mean([60, 64, 67, 72])
    assert plan.keys.positions[:, 1] == pytest.approx(style.sweep_centre[1] + (np.array([60, 64, 67, 72]) - mean) * 5)


def test_direction_flips_at_each_segment_and_rests_keep_height():
    melody = melody_from([60, 62, 64, REST, 65, 67, 69, 71], [1] * 8, [1, 0, 1, 0, 1, 0, 1, 1])
    plan = plan_motion(melody, paper_core(max_segment_notes=4, max_segment_beats=0))
    keys = plan.keys
    assert len(plan.segmentation) >= 2
    for s_index, s in enumerate(plan.segmentation):
        xs = keys.positions[s.first : s.stop, 0]
        if len(xs) > 1:
            assert np.all(np.sign(np.diff(xs)) == (1 if s_index % 2 == 0 else -1))
    assert keys.positions[3, 1] == pytest.approx(keys.positions[2, 1])  # the rest keeps the height


def test_out_of_reach_segment_is_scaled_to_fit():
    melody = melody_from([40, 100, 40, 100], [1, 1, 1, 1], [1, 0, 1, 1])
    style = paper_core(y_scale=60, max_segment_notes=0, max_segment_beats=0, v=4)
    plan = plan_motion(melody, style)
    y = plan.keys.positions[:, 1]
    assert plan.keys.y_factor[0] < 1
    assert y.max() == pytest.approx(style.reach_y[1]) or y.min() == pytest.approx(style.reach_y[0])


def test_beat_control_points_follow_intensity():
    # A loud beat pulls P2 toward G1 (straight above), a soft one toward G2 (toward the previous key).
    loud = plan_motion(melody_from([60, 62, 64, 65], [1] * 4, [0, 0, 1, 0], intensity=120), paper_core()).keys
    soft = plan_motion(melody_from([60, 62, 64, 65], [1] * 4, [0, 0, 1, 0], intensity=0), paper_core()).keys
    style = paper_core()
    assert loud.incoming[2] - loud.positions[2] == pytest.approx([0, style.l1 * 1.0, 0])
    assert abs(soft.incoming[2, 0] - soft.positions[2, 0]) == pytest.approx(style.l2)
    assert soft.incoming[2, 1] == pytest.approx(soft.positions[2, 1])
    # P1 mirrors P2 about the vertical through the key, moved toward it by reflectance.
    r = style.reflectance / 100
    mirrored = loud.positions[2] + r * (np.array([-1, 1, 1]) * (loud.incoming[2] - loud.positions[2]))
    assert loud.outgoing[2] == pytest.approx(mirrored)


def test_paper_a_is_larger_and_rounder_than_paper_b():
    melody = demo_melody()
    t = np.linspace(0, 24, 6000)
    paths = {name: plan_motion(melody, preset(name)).sample(t).right for name in ("paper-a", "paper-b")}

    def length(p):
        return np.linalg.norm(np.diff(p, axis=0), axis=1).sum()

    def height(p):
        return np.ptp(p[:, 1])

    assert length(paths["paper-a"]) > 1.3 * length(paths["paper-b"])
    assert height(paths["paper-a"]) > 1.3 * height(paths["paper-b"])


def test_left_hand_lifts_on_staccato_and_stretches_on_long_notes():
    melody = melody_from([60, 62, 64, 65], [0.5, 2, 1, 1], [1, 0, 1, 0], staccato=[1, 0, 0, 0])
    style = paper_core()
    plan = plan_motion(melody, style)
    rest = np.array(style.left_rest)
    onset = melody.onset_s
    assert plan.left.sample(onset) == pytest.approx(np.tile(rest, (4, 1)))
    lift_time = onset[0] + 0.5 * (onset[1] - onset[0])
    # A ½-beat staccato note lifts half as high as one of `lift_full_beats` (1 beat).
    assert plan.left.sample(lift_time)[0] == pytest.approx(rest + [0, style.lift * 0.5, 0])
    stretch_time = onset[1] + 0.7 * (onset[2] - onset[1])
    assert plan.left.sample(stretch_time)[0] == pytest.approx(rest + [style.stretch, 0, 0])


def test_waist_and_head_alternate_on_long_beats():
    melody = melody_from([60, 62, 64, 65, 67], [1, 0.5, 0.5, 2, 1], [1, 1, 0, 1, 1], intensity=60)
    style = paper_core(swing=8, nod=12)
    plan = plan_motion(melody, style)
    ends = melody.onset_s + melody.sound_s
    # Beats of >= 1 beat: entries 0, 3, 4 → +, −, + at half intensity; the ½-beat beat (1) does not sway.
    frames = plan.sample(ends[[0, 3, 4]] - 1e-9)
    assert frames.waist_lean == pytest.approx([4, -4, 4], abs=1e-3)  # the paper: vl5 about z, a lean
    assert frames.head_pitch == pytest.approx([6, -6, 6], abs=1e-3)
    # Between the first sway and the next long beat, the waist returns to rest at that beat's onset.
    assert plan.sample(melody.onset_s[3]).waist_lean[0] == pytest.approx(0, abs=1e-9)
    twist = plan_motion(melody, paper_core(swing=8, nod=12, waist_motion="twist")).sample(ends[[0, 3, 4]] - 1e-9)
    assert twist.waist_yaw == pytest.approx([4, -4, 4], abs=1e-3) and not twist.waist_lean.any()


def test_easing_rates():
    into_beat = Easing(Style().ease_to_beat)
    assert into_beat.end_rate > 1 and into_beat.progress(np.array([0.0, 1.0])) == pytest.approx([0, 1])
    after = Easing(Style().ease_after_beat)
    assert after.start_rate == 0
    tau = np.linspace(0, 1, 101)
    assert np.all(np.diff(after.progress(tau)) >= 0)


@pytest.mark.parametrize("n", [1, 2])
def test_tiny_melodies(n):
    melody = melody_from([60, 67][:n], [1, 1][:n], [1, 0][:n])
    plan = plan_motion(melody, Style())
    frames = plan.sample(np.linspace(-1, plan.duration_s + 1, 50))
    assert np.all(np.isfinite(frames.right)) and np.all(np.isfinite(frames.waist_yaw))


@pytest.mark.parametrize("name", ["paper-a", "paper-b"])
def test_the_paper_presets_segment_and_draw_as_the_paper_wrote(name):
    from midi_dancer.planner.segment import Objective, SegmentLimits, segment_melody

    melody, style = demo_melody(), preset(name)
    plan = plan_motion(melody, style)
    paper = segment_melody(melody, Objective(style.weights, style.v), "paper", SegmentLimits.none())
    assert plan.segmentation.method == "paper"
    assert [(s.first, s.stop) for s in plan.segmentation] == [(s.first, s.stop) for s in paper]
    assert plan.melody is melody or len(plan.melody) == len(melody)  # no groove, no held rests
    # No handle cap: every non-beat handle is smooth/2 long (the paper), however close the keys.
    keys = plan.keys
    inner = np.flatnonzero(~keys.is_beat)[1:-1]
    handles = np.linalg.norm(keys.outgoing[inner] - keys.positions[inner], axis=1)
    reach = (np.linalg.norm(keys.outgoing[inner] - keys.positions[inner], axis=1) > 0)
    assert np.allclose(handles[reach], style.smooth / 2, atol=1e-6)


def test_the_left_hand_stretches_on_notes_longer_than_a_beat_only():
    melody = melody_from([60, 62, 64, 65], [1, 1.5, 1, 1], [1, 0, 1, 0])
    style = preset("paper-a")
    plan = plan_motion(melody, style)
    rest = np.array(style.left_rest)
    onset = melody.onset_s
    one_beat = plan.left.sample(onset[0] + 0.7 * (onset[1] - onset[0]))[0]
    longer = plan.left.sample(onset[1] + 0.7 * (onset[2] - onset[1]))[0]
    assert one_beat == pytest.approx(rest)
    assert longer == pytest.approx(rest + [style.stretch, 0, 0])


def test_curves_keep_only_their_lengths_while_they_are_made():
    # Before: each block's arc-length table stayed alive through a view of its last column until all were
    # concatenated — 0.4 GB for a 400,000-note song's right hand, the peak of its plan.
    import tracemalloc

    from midi_dancer.planner.motion.curves import ARC_SAMPLES, Curves
    from midi_dancer.planner.motion.easing import LINEAR, EasingSet, easing

    k = 200_000
    rng = np.random.default_rng(3)
    points = rng.normal(size=(k, 4, 3))
    t0 = np.arange(k, dtype=float)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        curves = Curves(points, t0, t0 + 0.5, np.zeros(k, dtype=np.int64), EasingSet([easing(LINEAR)]))
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    all_tables = k * ARC_SAMPLES * 8
    assert len(curves.lengths) == k and peak < all_tables / 2, (peak, all_tables)
