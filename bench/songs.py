"""Long melodies for benchmarks: the real songs' melodies laid end to end (the demo song if none)."""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from midi_dancer.planner.music import Melody, load_song, melody_of, song_from_midi  # noqa: E402
from midi_dancer.planner.music.demo import demo_midi  # noqa: E402

from devtools.melodies import melody_from  # noqa: E402
from devtools.track_truth import available_songs  # noqa: E402


@functools.cache
def _source_melodies() -> list[Melody]:
    """Every real song's melody, loaded once per run."""
    melodies = [melody_of(load_song(p)) for p in available_songs()]
    return melodies or [melody_of(song_from_midi(demo_midi(), "demo"))]


def long_melody(entries: int | None = None, beats: float | None = None, bpm: float = 120.0) -> Melody:
    """Real melodies end to end, repeated as needed, cut to `entries` entries or to `beats` beats."""
    sources = _source_melodies()
    pitch, rhythm, beat, intensity, staccato = [], [], [], [], []
    count, total_beats = 0, 0.0
    while (entries is not None and count < entries) or (beats is not None and total_beats < beats):
        for m in sources:
            pitch.append(m.pitch)
            rhythm.append(m.rhythm_beats)
            beat.append(m.is_beat)
            intensity.append(m.intensity)
            staccato.append(m.staccato)
            count += len(m)
            total_beats += float(m.rhythm_beats.sum())
    arrays = [np.concatenate(x) for x in (pitch, rhythm, beat, intensity, staccato)]
    stop = entries if entries is not None else int(np.searchsorted(np.cumsum(arrays[1]), beats)) + 1
    p, r, b, i, s = (a[:stop] for a in arrays)
    return melody_from(p, r, b, bpm=bpm, intensity=i, staccato=s)
