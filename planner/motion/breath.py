"""A rest that breathes: while nothing sounds for a while, the right hand waits at its pose and both
wrists rise and fall slowly by `breath` mm instead of freezing mid-gesture (a still robot looks switched
off; a breathing one looks like a performer waiting)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..music import Melody
from ..music.melody import NO_VOICE
from ..music.texture import Texture
from ..style import Style

BREATH_MIN_S = 2.0  # silences (and rests of the danced melody) at least this long breathe
BREATH_HALF_S = 1.5  # one rise or one fall (s)
PREPARE_BEATS = 1.0  # the hand leaves its pose this long before the next note
HELD_REST_VOICE = -3  # `Melody.voice` of the two parts of a held rest


def breath_keys(texture: Texture, style: Style) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times (k,), height offsets (k, 1) mm, kinds (k,): all 0, ease in and out) of the breath."""
    times, values = [0.0], [0.0]
    if style.breath > 0:
        silent = np.concatenate([[False], ~texture.sounding, [False]])
        edges = np.flatnonzero(np.diff(silent.astype(np.int8)))
        ends = np.append(texture.start_s, texture.duration_s)
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            start, stop = float(ends[a]), float(max(ends[b], ends[a]))
            if stop - start < BREATH_MIN_S:
                continue
            rises = int((stop - start) // BREATH_HALF_S) - 1
            beat = [start + BREATH_HALF_S * (k + 1) for k in range(rises)]
            times += [start] + beat + [stop]
            values += [0.0] + [style.breath * (1 if k % 2 == 0 else -0.5) for k in range(rises)] + [0.0]
    t, v = np.array(times), np.array(values)
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    return t[keep], v[keep, None], np.zeros(int(keep.sum()), dtype=np.int64)


def is_held_rest(melody: Melody) -> np.ndarray:
    """Which entries are a long rest's two parts (`with_held_rests`): the right hand waits at its pose."""
    return np.zeros(len(melody), dtype=bool) if melody.voice is None else melody.voice == HELD_REST_VOICE


def with_held_rests(melody: Melody, style: Style) -> Melody:
    """The melody with every rest of at least BREATH_MIN_S split in two (when the style breathes): the
    right hand goes to its pose (the sweep's centre) as the rest begins, waits there, and leaves for the
    next note PREPARE_BEATS before it (at most half the rest) — instead of drifting through the silence
    toward the next key."""
    if style.breath <= 0:
        return melody
    long_rest = np.flatnonzero(melody.is_rest & (melody.sound_s >= BREATH_MIN_S) & ~is_held_rest(melody))
    if len(long_rest) == 0:
        return melody
    prepare = np.minimum(PREPARE_BEATS, melody.sound_beats[long_rest] / 2)
    waited = melody.sound_beats[long_rest] - prepare
    waited_s = melody.sound_s[long_rest] * waited / melody.sound_beats[long_rest]
    voice = np.full(len(melody), NO_VOICE) if melody.voice is None else melody.voice.copy()
    voice[long_rest] = HELD_REST_VOICE
    arrays = {f.name: np.array(getattr(melody, f.name)) for f in dataclasses.fields(melody)
              if isinstance(getattr(melody, f.name), np.ndarray)}  # (copies: the first parts shorten)
    arrays["voice"] = voice
    second = {name: values[long_rest] for name, values in arrays.items()}
    second["onset_beat"] = second["onset_beat"] + waited
    second["onset_s"] = second["onset_s"] + waited_s
    second["rhythm_beats"] = second["sound_beats"] = prepare
    second["sound_s"] = melody.sound_s[long_rest] - waited_s
    arrays["rhythm_beats"][long_rest] = arrays["sound_beats"][long_rest] = waited
    arrays["sound_s"][long_rest] = waited_s
    at = long_rest + 1
    return dataclasses.replace(melody, **{name: np.insert(values, at, second[name]) for name, values in arrays.items()})
