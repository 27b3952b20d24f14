"""The metrical level of the accents (Santiago et al. 2012, "Overcoming motor-rate limitations in online
synchronized robot dancing"): when beats come faster than `min_accent_s`, accent every second beat
(bars of an even number of beats), or else every bar's downbeat, instead of shrinking every motion.

The level is chosen bar by bar from the beat's length there, so a tempo change moves it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..music import Melody
from ..music.texture import Texture


def accent_step(texture: Texture, min_accent_s: float) -> np.ndarray:
    """Per beat of the texture: accent every 1, 2 or `bar_beats` beats (the same for every beat of a bar)."""
    bar = texture.bar - texture.bar.min()  # (bar numbers may start anywhere: a live window)
    period = (np.bincount(bar, texture.period_s) / np.bincount(bar))[bar]  # the bar's mean beat (s)
    even = texture.bar_beats % 2 == 0
    return np.where(period >= min_accent_s, 1, np.where(even & (2 * period >= min_accent_s), 2,
                                                         texture.bar_beats)).astype(np.int64)


def accented_beats(texture: Texture, min_accent_s: float) -> np.ndarray:
    """Which beats of the texture carry an accent at the chosen metrical level (a boolean mask)."""
    return texture.in_bar % accent_step(texture, min_accent_s) == 0


def thin_accents(melody: Melody, texture: Texture, min_accent_s: float) -> Melody:
    """The melody with isBeat kept only at accented beats: a beat entry keeps its accent when the beat of
    the texture nearest its onset is accented, or (off the grid, e.g. a drum hit) when its bar accents
    every beat."""
    if min_accent_s <= 0 or not melody.is_beat.any():
        return melody
    keep = accented_beats(texture, min_accent_s)
    step = accent_step(texture, min_accent_s)
    index = texture.beat_at(melody.onset_s)
    after = np.minimum(index + 1, len(texture) - 1)
    nearer = np.abs(texture.start_s[after] - melody.onset_s) < np.abs(texture.start_s[index] - melody.onset_s)
    nearest = np.where(nearer, after, index)
    on_grid = np.abs(texture.start_s[nearest] - melody.onset_s) <= 0.25 * texture.period_s[nearest]
    kept = np.where(on_grid, keep[nearest], step[nearest] == 1)
    return dataclasses.replace(melody, is_beat=melody.is_beat & kept)
