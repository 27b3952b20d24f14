"""Segmentation: objective values by hand, brute force against both methods, edge cases."""

import itertools

import numpy as np
import pytest
from midi_dancer.planner.segment import Objective, SegmentLimits, SegmentScorer, segment_melody
from midi_dancer.planner.segment.optimal import optimal_bounds
from midi_dancer.planner.segment.paper import paper_bounds

from devtools.melodies import REST, melody_from, random_melody

# Entries: C4 (beat, 1 beat), E4 (½), C5 (beat, ½), a rest (1), G4 (beat, 6 beats → clamped to 4).
WORKED = melody_from([60, 64, 72, REST, 67], [1, 0.5, 0.5, 1, 6], [1, 0, 1, 0, 1])
# Global density = 3 beats / 4 notes = 0.75.


@pytest.mark.parametrize(
    "bounds, terms",
    [
        # last is E4, no beat → f1 1; range 4 → |4−12|/12; density ½ → |.75−.5|; rhythm 1.5 → |1.5−2|/2
        ((0, 2), (1, 2 / 3, 0.25, 0.25)),
        # ends on a rest → f1 0; one note: range 0 → f2 1; density 1 → .25; rhythm 1.5
        ((2, 4), (0, 1, 0.25, 0.25)),
        # ends on a beat; range 0; density 1; rhythm 1 + min(6, 4) = 5 → |5−2|/2 clipped to 1
        ((3, 5), (0, 1, 0.25, 1)),
        # the whole melody: range 12 → f2 0; density .75 → f3 0; rhythm 7 → f4 1
        ((0, 5), (0, 0, 0, 1)),
    ],
)
def test_objective_terms_by_hand(bounds, terms):
    scorer = SegmentScorer(WORKED)
    got = scorer.terms(np.array([bounds[0]]), np.array([bounds[1]]))[:, 0]
    assert got == pytest.approx(terms)
    assert scorer.scores(np.array([bounds[0]]), np.array([bounds[1]]))[0] == pytest.approx(sum(terms) / 4)


def test_weights_and_v():
    scorer = SegmentScorer(WORKED, Objective(weights=(2, 0, 0, 1), v_beats=1.5))
    # [0, 2): f1 = 1, f4 = |1.5 − 1.5| / 1.5 = 0 → (2·1 + 1·0) / 3
    assert scorer.scores(np.array([0]), np.array([2]))[0] == pytest.approx(2 / 3)
    assert scorer.mean_score([(0, 2), (2, 5)]) == pytest.approx((2 / 3 + (2 * 0 + 1 * 1) / 3) / 2)


@pytest.mark.parametrize("weights, v", [((0, 0, 0, 0), 2), ((1, 1, 1), 2), ((1, -1, 1, 1), 2), ((1, 1, 1, 1), 0)])
def test_bad_objective_is_refused(weights, v):
    with pytest.raises(ValueError):
        Objective(weights=weights, v_beats=v)


def all_segmentations(n: int, min_notes: int = 2, max_notes: int | None = None):
    """Every way to cut n entries into runs of min_notes…max_notes (a run < 2·min_notes always allowed)."""
    if n < 2 * min_notes:
        yield [(0, n)]
        return
    top = n if max_notes is None else max_notes
    for cuts in itertools.product([False, True], repeat=n - 1):
        edges = [0] + [i + 1 for i, c in enumerate(cuts) if c] + [n]
        sizes = np.diff(edges)
        if sizes.min() >= min_notes and all(s <= top or s < 2 * min_notes for s in sizes):
            yield list(itertools.pairwise(edges))


@pytest.mark.parametrize("seed", range(40))
def test_optimal_equals_brute_force_and_paper_is_never_below(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 15))
    scorer = SegmentScorer(random_melody(rng, n), Objective(tuple(rng.uniform(0, 2, 4)), rng.uniform(1, 4)))
    brute = min(scorer.mean_score(b) for b in all_segmentations(n))
    optimal, _ = optimal_bounds(scorer)  # no limits: the paper's search space
    assert scorer.mean_score(optimal) == pytest.approx(brute, abs=1e-12)
    assert scorer.mean_score(paper_bounds(scorer)) >= brute - 1e-12


@pytest.mark.parametrize("seed", range(15))
def test_both_methods_respect_a_maximum_length(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(6, 15))
    scorer = SegmentScorer(random_melody(rng, n))
    limits = SegmentLimits(max_notes=4, max_beats=None)
    brute = min(scorer.mean_score(b) for b in all_segmentations(n, max_notes=4))
    bounds, _ = optimal_bounds(scorer, limits)
    assert scorer.mean_score(bounds) == pytest.approx(brute, abs=1e-12)
    paper = paper_bounds(scorer, limits)
    assert scorer.mean_score(paper) >= brute - 1e-12
    assert max(b - a for a, b in bounds + paper) <= 4


@pytest.mark.parametrize("method", ["optimal", "paper"])
def test_max_beats_limits_long_segments(method):
    melody = random_melody(np.random.default_rng(3), 40)
    unlimited = segment_melody(melody, method=method, limits=SegmentLimits.none())
    assert max(s.end_beat - s.start_beat for s in unlimited) > 5  # so the limit below has work to do
    for segment in segment_melody(melody, method=method, limits=SegmentLimits(max_notes=None, max_beats=5)):
        assert segment.end_beat - segment.start_beat <= 5 or segment.size < 4


def test_default_limits_are_two_bars_and_32_entries():
    limits = SegmentLimits()
    assert (limits.min_notes, limits.max_notes, limits.max_beats) == (2, 32, 8.0)
    with pytest.raises(ValueError):
        SegmentLimits(max_notes=2)


def test_the_paper_dp_is_not_always_optimal():
    """The reason for the exact method: on some melodies the paper's DP stops above the minimum."""
    worse = 0
    for seed in range(60):
        rng = np.random.default_rng(1000 + seed)
        scorer = SegmentScorer(random_melody(rng, 14))
        optimal, _ = optimal_bounds(scorer)
        worse += scorer.mean_score(paper_bounds(scorer)) > scorer.mean_score(optimal) + 1e-9
    assert worse > 0


@pytest.mark.parametrize("method", ["optimal", "paper"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_too_short_to_split_is_one_segment(method, n):
    melody = melody_from([60, 62, 64][:n], [1, 1, 1][:n], [1, 0, 1][:n])
    segmentation = segment_melody(melody, method=method)
    assert [(s.first, s.stop) for s in segmentation] == [(0, n)]


@pytest.mark.parametrize("method", ["optimal", "paper"])
def test_segments_tile_the_melody_in_time(method):
    melody = random_melody(np.random.default_rng(7), 60)
    segmentation = segment_melody(melody, method=method)
    segments = list(segmentation)
    assert segments[0].first == 0 and segments[-1].stop == len(melody)
    assert all(a.stop == b.first and a.end_s == pytest.approx(b.start_s) for a, b in itertools.pairwise(segments))
    assert all(s.size >= 2 for s in segments)
    assert segmentation.mean_score == pytest.approx(np.mean([s.score for s in segments]))
    assert segments[-1].end_beat == pytest.approx(float(melody.rhythm_beats.sum()))


@pytest.mark.parametrize(
    "pitches, rhythms, beats",
    [
        ([REST] * 6, [1.0] * 6, [0] * 6),  # all rests
        ([60, 62, 64, 65, 67, 69, 71, 72], [1.0] * 8, [0] * 8),  # no beats
        ([64] * 9, [0.5] * 9, [1, 0, 1, 0, 1, 0, 1, 0, 1]),  # identical pitches
        ([60, 72, 48, 67, 55], [16.0, 12.0, 8.0, 32.0, 20.0], [1, 1, 0, 1, 1]),  # very long notes
    ],
)
def test_edge_melodies_segment_with_both_methods(pitches, rhythms, beats):
    melody = melody_from(pitches, rhythms, beats)
    scorer = SegmentScorer(melody)
    brute = min(scorer.mean_score(b) for b in all_segmentations(len(melody)))
    for method in ("optimal", "paper"):
        segmentation = segment_melody(melody, method=method)
        assert 0.0 <= segmentation.mean_score <= 1.0
        assert sum(s.size for s in segmentation) == len(melody)
    assert segment_melody(melody, limits=SegmentLimits.none()).mean_score == pytest.approx(brute, abs=1e-12)


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown segmentation method"):
        segment_melody(WORKED, method="greedy")
