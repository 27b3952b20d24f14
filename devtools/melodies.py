"""Melodies built directly from arrays, for tests that need exact control of rests and beats."""

from __future__ import annotations

import numpy as np
from midi_dancer.planner.music import Melody, RhythmSource

REST = -1


def melody_from(pitches, rhythms, beats, bpm: float = 120.0, intensity=100.0, staccato=None) -> Melody:
    """A Melody with entries given as pitch (REST for a rest), rhythm in beats and isBeat flags.

    Staccato entries sound a third of their rhythm; the others sound all of it.
    """
    pitch = np.asarray(pitches, dtype=np.int64)
    rhythm = np.asarray(rhythms, dtype=np.float64)
    is_rest = pitch == REST
    short = np.zeros(len(pitch), dtype=bool) if staccato is None else np.asarray(staccato, dtype=bool) & ~is_rest
    sound = np.where(short, rhythm / 3, rhythm)
    onset_beat = np.concatenate([[0.0], np.cumsum(rhythm)[:-1]])
    seconds_per_beat = 60.0 / bpm
    return Melody(
        pitch=pitch,
        rhythm_beats=rhythm,
        intensity=np.where(is_rest, 0.0, np.broadcast_to(np.asarray(intensity, dtype=np.float64), pitch.shape)),
        is_beat=np.asarray(beats, dtype=bool) & ~is_rest,
        is_rest=is_rest,
        staccato=short,
        onset_s=onset_beat * seconds_per_beat,
        onset_beat=onset_beat,
        sound_beats=sound,
        sound_s=sound * seconds_per_beat,
        track=None,  # type: ignore[arg-type]  # not needed by the planner
        rhythm=RhythmSource("grid", np.zeros(0)),
    )


def random_melody(rng: np.random.Generator, n: int, rest_chance: float = 0.15, bpm: float = 120.0) -> Melody:
    """n entries: random pitches in two octaves, rhythms from common values, random beats, rests,
    intensities and staccato notes."""
    pitches = rng.integers(55, 80, n)
    rests = rng.random(n) < rest_chance
    rests[0] = rests[-1] = False
    pitches[rests] = REST
    rhythms = rng.choice([0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0], n)
    beats = rng.random(n) < 0.4
    intensity = rng.uniform(0, 120, n)
    staccato = rng.random(n) < 0.2
    return melody_from(pitches, rhythms, beats, bpm=bpm, intensity=intensity, staccato=staccato)
