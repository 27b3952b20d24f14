"""Online segmentation: committed segments never change, tile the melody, and stay near offline."""

import numpy as np
import pytest
from midi_dancer.planner.segment import SegmentScorer, segment_melody
from midi_dancer.planner.segment.online import OnlineSegmenter

from devtools.melodies import random_melody


@pytest.mark.parametrize("seed", range(5))
def test_note_by_note_commits_are_final_and_tile_the_melody(seed):
    melody = random_melody(np.random.default_rng(seed), 120)
    online = OnlineSegmenter()
    history = []
    for n in range(1, len(melody) + 1):
        online.update(melody.entries(0, n))
        history.append(list(online.committed))
    online.finish(melody)
    for earlier, later in zip(history, history[1:], strict=False):
        assert later[: len(earlier)] == earlier  # a commit is never taken back
    bounds = online.committed
    assert bounds[0][0] == 0 and bounds[-1][1] == len(melody)
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:], strict=False))
    scorer = SegmentScorer(melody)
    offline = segment_melody(melody).mean_score
    assert scorer.mean_score(bounds) <= offline * 1.25 + 0.02  # close to the offline optimum
    assert scorer.mean_score(bounds) >= offline - 1e-9  # and, being a segmentation, never below it
