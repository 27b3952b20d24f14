"""Waist sway and head nod: the paper's (§5.6.2, Fig. 10–12: rotations only, alternating sides on long
beats), or on the meter (`meter_body_keys`).

For each entry: a beat note of at least `sway_min_beats` beats plans a return from the current angle
to rest over the beats accumulated since the last sway (Fig. 11), then a rotation to
intensity/120 · amplitude · direction over the note (Fig. 12), and flips the direction; other entries
accumulate their beats. With nothing accumulated the rotation starts from the current angle, so the
curve never jumps. After the last sway the angle returns to rest by the end.
The head uses the same algorithm with `nod` instead of `swing`.
"""

from __future__ import annotations

import numpy as np

from ..music import Melody
from ..music.melody import INTENSITY_MAX
from ..music.texture import Texture
from ..style import Style

CALM = 0.35  # a settling phrase's beats move this share of the body's amplitude
RETURN, SWING, HIT = 0, 1, 2  # easing kinds (index into the plan's body EasingSet): ease in and out, ease
# out (a quick start, a gentle settle), and into a beat (arrive fast, stop dead)


def sway_keys(melody: Melody, min_beats: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times (k,), unit angles (k,) in [−1, 1], easing kind into each key (k,)); multiply by the amplitude."""
    ends = np.append(melody.onset_s[1:], melody.onset_s[-1] + melody.sound_s[-1])
    times, angles, kinds = [float(melody.onset_s[0])], [0.0], [RETURN]
    direction = 1.0
    sways = np.flatnonzero(melody.is_beat & ~melody.is_rest & (melody.rhythm_beats >= min_beats))
    for i in sways:
        start, end = float(melody.onset_s[i]), float(ends[i])
        if start > times[-1]:  # beats accumulated since the last sway: return to rest (or stay there)
            times.append(start)
            angles.append(0.0)
            kinds.append(RETURN)
        if end > times[-1]:
            times.append(end)
            angles.append(float(np.clip(melody.intensity[i] / INTENSITY_MAX, 0.0, 1.0)) * direction)
            kinds.append(SWING)
            direction = -direction
    final = float(ends[-1])
    if final > times[-1] or len(times) == 1:
        times.append(max(final, times[-1] + 1e-3))
        angles.append(0.0)
        kinds.append(RETURN)
    return np.array(times), np.array(angles), np.array(kinds)


def bar_sides(texture: Texture, repeats: list[tuple[float, float, float]] = ()) -> np.ndarray:
    """The side (±1) the waist leans to at each bar's downbeat (index: bar − the first bar): alternating,
    except that the bars of a repeated motif take the sides of the bars where it was first heard, so the
    body moves the same way under the same figure. `repeats`: (first start s, repeat start s, length s),
    in time order."""
    bar = texture.bar - texture.bar.min()
    sides = np.where(np.arange(int(bar.max()) + 1) % 2 == 0, 1.0, -1.0)
    for first_s, repeat_s, length_s in repeats:
        a, b = bar[texture.beat_at(np.array([first_s, repeat_s]))]
        count = int(bar[texture.beat_at(np.array([repeat_s + length_s]))][0] - b) + 1
        if a + count <= b:  # the first occurrence is over before the repeat begins
            sides[b : b + count] = sides[a : a + count]
    return sides


def lean_side(texture: Texture, t_s: np.ndarray, sides: np.ndarray | None = None) -> np.ndarray:
    """The side (±1) the waist leans to at the downbeat of the bar holding each time (`bar_sides`;
    alternating by bar when not given)."""
    sides = bar_sides(texture) if sides is None else sides
    return sides[texture.bar[texture.beat_at(t_s)] - texture.bar.min()]


def meter_body_keys(texture: Texture, accented: np.ndarray, size: np.ndarray, style: Style,
                    sides: np.ndarray | None = None, calm: np.ndarray | None = None
                    ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The body on the meter (style `body_rhythm = "meter"`): ((times, waist (k, 2) degrees lean and twist,
    kinds), (times, head (k, 1) degrees, kinds)) for a texture, its accented beats and the motion's size
    at each beat.

    Waist: one side-to-side move per bar, alternating (or as `sides`, per bar, says: `bar_sides`): the
    downbeat at the extreme (`swing`), each accented
    beat a step of the way to the other side, held at the beat (an ease in and out between accents), so
    the torso is still when the hands stop. Head: a nod down at each accented beat, `nod` times its
    metrical weight (the downbeat strongest), arriving fast and stopping dead, then back up halfway to the
    next accent. Beats in which nothing sounds bring both back to rest; beats marked `calm` (a phrase
    settling) move CALM times as much.
    """
    waist_t, waist_v, waist_k, head_t, head_v, head_k = [], [], [], [], [], []
    side_of = lean_side(texture, texture.start_s, sides)
    if calm is not None:
        size = np.where(calm, CALM * size, size)
    twist = style.waist_motion == "twist"
    beats = np.flatnonzero(accented)
    weight = texture.weight
    for n, i in enumerate(beats):
        t = float(texture.start_s[i])
        sounding = bool(texture.sounding[i])
        side = float(side_of[i])
        travel = 1.0 - 2.0 * texture.in_bar[i] / texture.bar_beats[i]  # +1 at the downbeat, toward −1
        angle = side * travel * style.swing * size[i] if sounding else 0.0
        waist_t.append(t)
        waist_v.append((0.0, angle) if twist else (angle, 0.0))
        waist_k.append(RETURN)
        if head_t and t <= head_t[-1]:
            continue
        head_t.append(t)
        head_v.append((style.nod * weight[i] * size[i] if sounding else 0.0,))
        head_k.append(HIT if sounding else RETURN)
        following = float(texture.start_s[beats[n + 1]]) if n + 1 < len(beats) else texture.duration_s
        if sounding and following > t + 1e-3:
            head_t.append((t + following) / 2)
            head_v.append((0.0,))
            head_k.append(SWING)
    for times, values, kinds in ((waist_t, waist_v, waist_k), (head_t, head_v, head_k)):
        end = max(texture.duration_s, (times[-1] if times else 0.0) + 1e-3)
        if not times or end > times[-1] + 1e-6:
            times.append(end)
            values.append((0.0,) * (2 if values is waist_v else 1))
            kinds.append(RETURN)
    return ((np.array(waist_t), np.array(waist_v), np.array(waist_k)),
            (np.array(head_t), np.array(head_v), np.array(head_k)))


def paper_body_keys(melody: Melody, style: Style
                    ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The paper's body (style `body_rhythm = "long-notes"`): `sway_keys` as ((times, waist (k, 2) degrees
    lean and twist, kinds), (times, head (k, 1) degrees, kinds))."""
    times, unit, kinds = sway_keys(melody, style.sway_min_beats)
    return body_from_unit(times, unit, kinds, style)


def body_from_unit(times: np.ndarray, unit: np.ndarray, kinds: np.ndarray, style: Style
                   ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Waist and head keys from one unit sway angle in [−1, 1]: the waist `swing` times it (leaning or
    twisting, as the style says), the head `nod` times it."""
    zero = np.zeros(len(unit))
    waist = np.stack([zero, style.swing * unit] if style.waist_motion == "twist" else [style.swing * unit, zero], 1)
    return (times, waist, kinds), (times, style.nod * unit[:, None], kinds)
