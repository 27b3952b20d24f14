"""Left wrist (paper §5.6.1): stretch outward on long notes, a piano-like lift and drop on staccato notes,
and back toward the rest pose otherwise.

Keys per melody note (seconds, mm):
- every note's onset: the rest pose (after a staccato lift this is the drop: it accelerates and stops
  dead, like a key struck);
- a staccato note: the lift, `lift` mm above rest (less for notes shorter than `lift_full_beats`, in
  proportion), halfway to the next onset, reached with an accelerate-then-stop curve;
- a note sounding longer than `long_note` beats: the stretch, `stretch` mm outward (to the character's
  left), reached at 70 % of the note's interval with a smooth ease, then back to rest by the next onset.
Beyond the paper, `with_pulse` gives it a job in bars where those keys leave it at rest.
"""

from __future__ import annotations

import numpy as np

from ..music import Melody
from ..music.texture import STRONG_WEIGHT, Texture
from ..style import Style

SMOOTH, HIT = 0, 1  # easing kinds used here (index into the plan's left-hand EasingSet)
STRETCH_AT = 0.7  # fraction of the note's interval at which the stretch is reached
LIFT_AT = 0.5  # fraction of the staccato note's interval at which the lift peaks


def left_hand_keys(melody: Melody, style: Style, size: np.ndarray | None = None,
                   phrase_end: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times (k,), positions (k, 3), easing kind into each key (k,)) of the left wrist; `size` (per
    entry, `dynamics.motion_size`) scales the stretch and the lift; a note that ends a phrase
    (`phrase_end`, when the style settles) opens the left hand as a long note does, through the rest
    after it (the stretch at 70 % of the way to the next note)."""
    rest = np.array(style.left_rest, dtype=np.float64)
    size = np.ones(len(melody)) if size is None else size
    opens = np.zeros(len(melody), dtype=bool) if phrase_end is None or style.settle <= 0 else phrase_end
    song_end = float(melody.onset_s[-1] + melody.sound_s[-1])
    note_onsets = melody.onset_s[~melody.is_rest]
    next_note = np.append(note_onsets, song_end)[np.searchsorted(note_onsets, melody.onset_s, side="right")]
    outward = np.array([style.stretch, 0.0, 0.0])
    up = np.array([0.0, style.lift, 0.0])
    notes = np.flatnonzero(~melody.is_rest)
    ends = np.append(melody.onset_s[1:], melody.onset_s[-1] + melody.sound_s[-1])
    times, positions, kinds = [], [], []
    dropping = False
    for i in notes:
        start, interval = melody.onset_s[i], ends[i] - melody.onset_s[i]
        if not times or start > times[-1]:
            times.append(start)
            positions.append(rest)
            kinds.append(HIT if dropping else SMOOTH)
        dropping = False
        if opens[i] and next_note[i] > start:  # a phrase's end: open through the rest after it
            times.append(start + STRETCH_AT * (next_note[i] - start))
            positions.append(rest + outward * size[i])
            kinds.append(SMOOTH)
        elif melody.staccato[i] and interval > 0:
            times.append(start + LIFT_AT * interval)
            beats = melody.rhythm_beats[i]
            positions.append(rest + up * min(1.0, beats / style.lift_full_beats) * size[i])
            kinds.append(HIT)
            dropping = True
        elif melody.sound_beats[i] > style.long_note and interval > 0:
            times.append(start + STRETCH_AT * interval)
            positions.append(rest + outward * size[i])
            kinds.append(SMOOTH)
    end = float(ends[-1])
    if end > times[-1]:
        times.append(end)
        positions.append(rest)
        kinds.append(HIT if dropping else SMOOTH)
    return np.array(times), np.array(positions), np.array(kinds)


def with_pulse(keys: tuple[np.ndarray, np.ndarray, np.ndarray], texture: Texture, accented: np.ndarray,
               size: np.ndarray, style: Style) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The left hand's keys with a pulse in every sounding bar in which they leave it at rest (no long or
    staccato note): it drops to rest on each accented strong beat (the downbeat, and the middle of an
    even bar of four or more) — arriving fast and stopping dead, like a conductor's beat — and rises
    `left_pulse` mm (times the beat's weight and the motion's size) halfway to the next one."""
    times, positions, kinds = keys
    if style.left_pulse <= 0:
        return keys
    rest = np.array(style.left_rest, dtype=np.float64)
    moving = np.linalg.norm(positions - rest, axis=1) > 1e-6
    bar = texture.bar - texture.bar.min()  # (bar numbers may start anywhere: a live window)
    bar_of_key = bar[texture.beat_at(times)]
    busy = np.zeros(int(bar.max()) + 1, dtype=bool)
    busy[bar_of_key[moving]] = True
    weight = texture.weight  # (a property: computed once, not once a beat)
    strong = accented & (weight >= STRONG_WEIGHT) & texture.sounding & ~busy[bar]
    beats = np.flatnonzero(strong)
    if len(beats) == 0:
        return keys
    idle_bar = np.zeros_like(busy)
    idle_bar[bar[beats]] = True
    keep = ~idle_bar[bar_of_key] | (times < texture.start_s[beats[0]])
    new_t, new_p, new_k = [], [], []
    for n, i in enumerate(beats):
        t = float(texture.start_s[i])
        bar_end = float(texture.start_s[i] + texture.period_s[i] * (texture.bar_beats[i] - texture.in_bar[i]))
        following = float(texture.start_s[beats[n + 1]]) if n + 1 < len(beats) else bar_end
        new_t += [t, (t + min(following, bar_end)) / 2]
        new_p += [rest, rest + np.array([0.0, style.left_pulse * weight[i] * size[i], 0.0])]
        new_k += [HIT, SMOOTH]
    all_t = np.concatenate([times[keep], new_t])
    all_p = np.vstack([positions[keep], np.array(new_p)])
    all_k = np.concatenate([kinds[keep], new_k]).astype(np.int64)
    order = np.argsort(all_t, kind="stable")
    all_t, all_p, all_k = all_t[order], all_p[order], all_k[order]
    distinct = np.concatenate([[True], np.diff(all_t) > 1e-6])
    return all_t[distinct], all_p[distinct], all_k[distinct]
