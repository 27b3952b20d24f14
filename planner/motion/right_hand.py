"""Right wrist (paper §5.1–5.4, Fig. 9): keys in a frontal plane, cubic Bézier paths, speed functions.

Keys (eqs. 6–8, with the spec's timing decision): one key per melody entry, reached at its onset.
Within a segment, x is linear in beats and sweeps `x_available` mm in one direction; the direction flips
at each segment, so the wrist sweeps between the two ends of the sweep. y = centre + (pitch − the
segment's mean pitch) · y_scale; a segment whose keys would leave the reach area has its y offsets
scaled to fit; a rest keeps the previous height. z is the plane's distance.

Control points: a non-beat key passes smoothly (handles along previous key → next key, `smooth` mm
apart, each at most `handle_fraction` of its chord); a beat key gets G1 = L1 (scaled by the curve's
beats) above the key and G2 = L2 toward the previous key, P2 between them by intensity, and P1 the
mirror image of P2 moved toward the key by `reflectance`. Every control point is pulled into the reach
box along its handle, so each curve (inside the hull of its control points) stays in reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..music import Melody
from ..music.melody import INTENSITY_MAX
from ..segment import Segmentation
from ..style import Style
from .breath import is_held_rest

MOTIF_MAX_MOVE = 0.75  # a repeat is redrawn only if no key moves more than this share of x_available
MOTIF_MAX_SPEEDUP = 1.25  # … and its keys ask at most this much more speed than the sweep's there

# Easing kinds of the right-hand curves (index into the plan's EasingSet).
UNIFORM, TO_BEAT, BEAT_TO_BEAT, AFTER_BEAT = range(4)


@dataclass(frozen=True)
class RightHandKeys:
    """Keys and control points of the right wrist, one row per melody entry (mm, body frame)."""

    times_s: np.ndarray  # (n,) onset of each entry
    positions: np.ndarray  # (n, 3)
    incoming: np.ndarray  # (n, 3) P2 of the curve into each key (row 0 unused)
    outgoing: np.ndarray  # (n, 3) P1 of the curve out of each key (last row unused)
    is_beat: np.ndarray  # (n,) beat keys: accent and pause
    segment: np.ndarray  # (n,) index of the segment of each key
    direction: np.ndarray  # (n,) +1 / −1: the sweep's x direction in that segment
    y_factor: np.ndarray  # (segments,) how much each segment's pitch offsets were scaled to fit (1 = none)

    def curve_points(self) -> np.ndarray:
        """Control points (n − 1, 4, 3) of the curves between consecutive keys."""
        return np.stack([self.positions[:-1], self.outgoing[:-1], self.incoming[1:], self.positions[1:]], axis=1)

    def curve_kinds(self) -> np.ndarray:
        """Easing kind of each curve: into a beat, beat to beat, after a beat, or uniform."""
        start, end = self.is_beat[:-1], self.is_beat[1:]
        return np.select([end & start, end, start], [BEAT_TO_BEAT, TO_BEAT, AFTER_BEAT], UNIFORM)


def plan_right_hand(melody: Melody, segmentation: Segmentation, style: Style, first_segment: int = 0,
                    open_end_beats: float = 0.0, fixed: dict[int, np.ndarray] | None = None,
                    size: np.ndarray | None = None, side: np.ndarray | None = None,
                    phrase_end: np.ndarray | None = None,
                    passages: list[tuple[np.ndarray, np.ndarray]] = ()) -> RightHandKeys:
    """Keys and control points of the right wrist for a melody.

    For a live window of a longer melody: `first_segment` is the global index of the first segment (it
    sets the sweep directions), a last segment still open sweeps as if it lasted at least
    `open_end_beats`, and `fixed` keeps the positions of keys already drawn (entry index → xyz mm).
    `size` (n,), when given, scales each entry's motion (`dynamics.motion_size`): its key about the
    sweep's centre, and its accent handles (L1, L2). A held rest (`breath.with_held_rests`) is at the
    sweep's centre. `side` (n,), when given, is the side (±1) the body leans to in each entry's bar: a
    repeated motif is mirrored when the body leans the other way (so the audience sees the same figure,
    mirrored with the body), else when the sweep runs the other way. `phrase_end` (n,) marks the notes
    that end a phrase (`music.phrase`): the rest after one opens the hand — `settle` mm out to the
    character's right and half that down from the note's key (times the size). `passages` are the
    melody's repeated passages (`music.motif.repeated_passages`: first hearing, repeat) to redraw.
    """
    n = len(melody)
    seg_of = np.zeros(n, dtype=np.int64)
    for k, s in enumerate(segmentation):
        seg_of[s.first : s.stop] = k
    seg_of += first_segment
    direction = np.where(seg_of % 2 == 0, 1.0, -1.0)
    positions = np.empty((n, 3))
    positions[:, 0] = _sweep_x(melody, segmentation, style, first_segment, open_end_beats)
    positions[:, 1], y_factor = _heights(melody, segmentation, style)
    positions[:, 2] = style.plane_z
    size = np.ones(n) if size is None else np.asarray(size, dtype=np.float64)
    centre = np.array([*style.sweep_centre, style.plane_z])
    positions = centre + (positions - centre) * size[:, None]
    if phrase_end is not None and style.settle > 0:
        after = np.flatnonzero(phrase_end[:-1] & melody.is_rest[1:]) + 1
        open_hand = np.array([-style.settle, -style.settle / 2, 0.0])
        positions[after] = positions[after - 1] + open_hand * size[after, None]
    positions[is_held_rest(melody)] = centre  # a long silence waits at the pose
    if passages and not fixed:
        positions = _repeat_motifs(positions, melody.onset_s, passages, direction if side is None else side, size,
                                   style)
    positions[:, 0] = np.clip(positions[:, 0], *style.reach_x)  # (an opened hand, a redrawn figure: in reach)
    positions[:, 1] = np.clip(positions[:, 1], *style.reach_y)
    for i, position in (fixed or {}).items():
        positions[i] = position
    is_beat = melody.is_beat & ~melody.is_rest
    incoming, outgoing = _control_points(melody, positions, is_beat, direction, style, size)
    return RightHandKeys(melody.onset_s.copy(), positions, incoming, outgoing, is_beat, seg_of, direction, y_factor)


def _repeat_motifs(positions: np.ndarray, onset_s: np.ndarray, passages: list[tuple[np.ndarray, np.ndarray]],
                   side: np.ndarray, size: np.ndarray, style: Style) -> np.ndarray:
    """Keys (at their onsets, s) where a passage comes back (`passages`: `music.motif.repeated_passages`)
    moved toward its first hearing's shape — the keys about their centre, mirrored in x when `side` (±1
    per entry) differs at the two starts, scaled by the repeat's mean size over the first's (a quieter
    repeat draws the same figure smaller: `dynamics`) — by `motif` (1: the same shape), centred where the
    sweep had put the repeat (so repeats do not walk off across the reach) and moved as a whole into the
    reach box (plan_right_hand then holds it at the edge if it is larger). Passages are redrawn in time order
    from the keys as already redrawn (a third hearing copies the first); a passage that overlaps keys an
    earlier one redrew keeps them and places its own keys to continue from them. A repeat whose figure
    would land more than MOTIF_MAX_MOVE of the sweep from where the sweep has its keys, or that would
    make the hand move from key to key (the passage and the curves into and out of it) faster than
    MOTIF_MAX_SPEEDUP times the sweep's own fastest there, is left as the sweep drew it: the arm would
    leap to it and back (on upper-body-8, redrawing every repeat asked up to 10× a servo's speed)."""
    out = positions.copy()
    redrawn = np.zeros(len(out), dtype=bool)
    for first, repeat in passages:
        mirror = np.array([side[repeat[0]] * side[first[0]], 1.0, 1.0])
        scale = float(np.mean(size[repeat]) / max(float(np.mean(size[first])), 1e-9))
        shape = (out[first] - out[first].mean(axis=0)) * mirror * scale
        new = ~redrawn[repeat]
        if new.all():
            wanted = positions[repeat].mean(axis=0) + shape
            for axis, (low, high) in enumerate((style.reach_x, style.reach_y)):  # moved whole into reach
                wanted[:, axis] += max(0.0, low - wanted[:, axis].min()) - max(0.0, wanted[:, axis].max() - high)
        else:  # it overlaps keys a passage redrew already: continue from them
            wanted = shape + (out[repeat[~new]] - shape[~new]).mean(axis=0)
        if np.abs(wanted[new] - positions[repeat[new]]).max(initial=0.0) > MOTIF_MAX_MOVE * style.x_available:
            continue  # the figure would land far from where the sweep is: the arm would leap
        around = slice(max(int(repeat[0]) - 1, 0), min(int(repeat[-1]) + 2, len(out)))
        trial = out[around].copy()  # (only the keys around the passage: a copy of all was quadratic)
        trial[repeat[new] - around.start] = (1 - style.motif) * out[repeat[new]] + style.motif * wanted[new]
        if _peak_speed(onset_s[around], trial) > MOTIF_MAX_SPEEDUP * _peak_speed(onset_s[around], positions[around]):
            continue  # the figure would make the hand faster than the sweep there: leave it
        out[around] = trial
        redrawn[repeat] = True
    return out


def _peak_speed(times_s: np.ndarray, keys: np.ndarray) -> float:
    """The fastest key-to-key chord speed (mm/s) through consecutive keys."""
    if len(keys) < 2:
        return 0.0
    return float(np.max(np.linalg.norm(np.diff(keys, axis=0), axis=1) / np.maximum(np.diff(times_s), 1e-3)))


def _sweep_x(melody: Melody, segmentation: Segmentation, style: Style, first_segment: int = 0,
             open_end_beats: float = 0.0) -> np.ndarray:
    """x of every key: linear in beats across each segment, alternating direction."""
    x = np.empty(len(melody))
    left_end = style.sweep_centre[0] - style.x_available / 2
    for k, s in enumerate(segmentation):
        span = max(s.end_beat - s.start_beat, open_end_beats if k == len(segmentation) - 1 else 0.0, 1e-9)
        fraction = (melody.onset_beat[s.first : s.stop] - s.start_beat) / span
        forward = (k + first_segment) % 2 == 0
        x[s.first : s.stop] = left_end + style.x_available * (fraction if forward else 1.0 - fraction)
    return x


def _heights(melody: Melody, segmentation: Segmentation, style: Style) -> tuple[np.ndarray, np.ndarray]:
    """y of every key, and the per-segment scale factor that kept it in reach.

    The paper (eq. 8, `register` 0): y = centre + (pitch − the segment's mean pitch) · y_scale, each
    segment's offsets scaled down to fit the reach if they must. With `register` r > 0 the reference is
    (1 − r) · the segment's mean + r · the whole melody's mean pitch, so a higher phrase sits higher;
    then one factor for the whole melody fits its 1st–99th percentile offsets into the reach (the order
    of heights across segments survives) and the rare note beyond is held at the reach's edge.
    """
    y = np.full(len(melody), np.nan)
    centre = style.sweep_centre[1]
    low, high = style.reach_y
    factors = np.ones(len(segmentation))
    all_notes = ~melody.is_rest
    song_mean = float(np.mean(melody.pitch[all_notes])) if all_notes.any() else 0.0
    for k, s in enumerate(segmentation):
        notes = ~melody.is_rest[s.first : s.stop]
        if not notes.any():
            continue
        pitch = melody.pitch[s.first : s.stop].astype(np.float64)
        reference = (1.0 - style.register) * pitch[notes].mean() + style.register * song_mean
        offset = (pitch - reference) * style.y_scale
        factor = 1.0
        if style.register == 0:
            factor = _fit(offset[notes], high - centre, centre - low)
        factors[k] = factor
        y[s.first : s.stop] = np.where(notes, centre + factor * offset, np.nan)
    if style.register > 0 and all_notes.any():
        offset = y[all_notes] - centre
        factor = _fit(np.percentile(offset, [1, 99]), high - centre, centre - low)
        y = np.clip(centre + factor * (y - centre), low, high)
        factors[:] = factor
    # Rests (and a first entry without a note) keep the previous height.
    filled = np.flatnonzero(~np.isnan(y))
    if len(filled) == 0:
        return np.full(len(melody), centre), factors
    index = np.maximum.accumulate(np.where(~np.isnan(y), np.arange(len(y)), -1))
    return np.where(index >= 0, y[np.maximum(index, 0)], centre), factors


def _fit(offsets: np.ndarray, up: float, down: float) -> float:
    """The largest factor ≤ 1 that keeps every offset (mm) within `up` above and `down` below."""
    needed = np.where(offsets > 0, offsets / max(up, 1e-12), -offsets / max(down, 1e-12))
    return float(1.0 / max(1.0, needed.max(initial=0.0)))


def _control_points(
    melody: Melody, keys: np.ndarray, is_beat: np.ndarray, direction: np.ndarray, style: Style, size: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(incoming P2, outgoing P1) of every key (the accent handles scaled by each key's `size`)."""
    n = len(keys)
    prev_key = np.vstack([keys[:1], keys[:-1]])
    next_key = np.vstack([keys[1:], keys[-1:]])
    chord_in = np.linalg.norm(keys - prev_key, axis=1)
    chord_out = np.linalg.norm(next_key - keys, axis=1)

    # Non-beat keys: a smooth pass, handles along previous → next key.
    tangent = next_key - prev_key
    tangent_norm = np.linalg.norm(tangent, axis=1)
    fallback = np.zeros((n, 3))
    fallback[:, 0] = direction  # no neighbours apart: along the sweep
    tangent = np.where(tangent_norm[:, None] > 1e-9, tangent / np.maximum(tangent_norm, 1e-12)[:, None], fallback)
    half = style.smooth / 2
    cap = style.handle_fraction  # 0: no cap (the paper)
    incoming = keys - tangent * (np.minimum(half, cap * chord_in) if cap else np.full(n, half))[:, None]
    outgoing = keys + tangent * (np.minimum(half, cap * chord_out) if cap else np.full(n, half))[:, None]

    # Beat keys: G1 above (L1 · beats of the incoming curve), G2 toward the previous key (L2).
    beats_in = np.concatenate([[melody.rhythm_beats[0]], melody.rhythm_beats[:-1]])
    l1 = style.l1 * np.minimum(beats_in, style.l1_max_beats or np.inf) * size  # 0: no cap (the paper)
    toward_prev = np.sign(prev_key[:, 0] - keys[:, 0])
    toward_prev = np.where(toward_prev == 0, -direction, toward_prev)
    weight = np.clip(melody.intensity / INTENSITY_MAX, 0.0, 1.0)
    beat_in = keys.copy()
    beat_in[:, 0] += (1.0 - weight) * toward_prev * style.l2 * size  # G2 + w · (G1 − G2)
    beat_in[:, 1] += weight * l1
    reflex = beat_in.copy()
    reflex[:, 0] = 2 * keys[:, 0] - beat_in[:, 0]  # mirror about the vertical line through the key
    beat_out = keys + (style.reflectance / 100.0) * (reflex - keys)
    incoming = np.where(is_beat[:, None], beat_in, incoming)
    outgoing = np.where(is_beat[:, None], beat_out, outgoing)
    box = (style.reach_x, style.reach_y)
    return _into_box(keys, incoming, box), _into_box(keys, outgoing, box)


def _into_box(keys: np.ndarray, points: np.ndarray, box: tuple[tuple[float, float], tuple[float, float]]) -> np.ndarray:
    """Pull each control point toward its key until it lies in the x–y box (keys are inside)."""
    handle = points - keys
    scale = np.ones(len(keys))
    for axis, (low, high) in enumerate(box):
        h = handle[:, axis]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            limit = np.where(h > 0, (high - keys[:, axis]) / h, np.where(h < 0, (low - keys[:, axis]) / h, np.inf))
        scale = np.minimum(scale, np.clip(limit, 0.0, 1.0))
    return keys + handle * scale[:, None]
