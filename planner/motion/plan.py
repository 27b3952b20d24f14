"""The MotionPlan: every channel of the performance as timed curves, sampled vectorised at any times."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..music import Melody, Song, melody_of
from ..segment import Objective, Segmentation, SegmentLimits, segment_melody
from ..style import Style
from .body import RETURN, SWING, sway_keys
from .curves import Curves
from .easing import LINEAR, EasingSet, easing
from .keyframes import keyframe_curves
from .left_hand import HIT, SMOOTH, left_hand_keys
from .right_hand import AFTER_BEAT, BEAT_TO_BEAT, TO_BEAT, UNIFORM, RightHandKeys, plan_right_hand

EASE_IN_OUT = (0.42, 0.0, 0.58, 1.0)  # smooth start and stop (left hand, body return)
EASE_OUT = (0.2, 0.6, 0.35, 1.0)  # quick start, gentle settle (body swing, Fig. 12)


@dataclass(frozen=True)
class MotionFrames:
    """Samples of a plan: times (k,) s; right, left (k, 3) mm; waist_yaw, head_pitch (k,) degrees."""

    t: np.ndarray
    right: np.ndarray
    left: np.ndarray
    waist_yaw: np.ndarray
    head_pitch: np.ndarray


@dataclass(frozen=True)
class MotionPlan:
    """The performance: right and left wrist paths, waist yaw and head pitch, with their key events."""

    right: Curves  # 3-D, mm
    left: Curves  # 3-D, mm
    sway: Curves  # 1-D, unit angle in [−1, 1]; waist = swing·sway, head = nod·sway
    keys: RightHandKeys
    segmentation: Segmentation
    style: Style
    duration_s: float

    def sample(self, t: np.ndarray) -> MotionFrames:
        """Every channel at times t (seconds); before the start and after the end the pose holds."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        sway = self.sway.sample(t)[:, 0]
        return MotionFrames(t, self.right.sample(t), self.left.sample(t),
                            self.style.swing * sway, self.style.nod * sway)

    @property
    def key_times_s(self) -> np.ndarray:
        """Every time (s, sorted, unique) at which a channel has a key: the right hand's keys, the left
        hand's and the sway's segment starts (profiled streaming plans its moves between these)."""
        return np.unique(np.concatenate([self.keys.times_s, self.left.t0, self.sway.t0]))

    @property
    def beat_times(self) -> np.ndarray:
        """Times (s) of the beat keys: the accents, where the right hand stops dead."""
        return self.keys.times_s[self.keys.is_beat]

    def events(self) -> list[dict]:
        """One record per right-hand key: time, position, beat, segment (for JSON and tables)."""
        k = self.keys
        return [
            {"t_s": round(float(k.times_s[i]), 4), "x_mm": round(float(k.positions[i, 0]), 2),
             "y_mm": round(float(k.positions[i, 1]), 2), "z_mm": round(float(k.positions[i, 2]), 2),
             "beat": bool(k.is_beat[i]), "segment": int(k.segment[i])}
            for i in range(len(k.times_s))
        ]


def segment_with_style(melody: Melody, style: Style) -> Segmentation:
    """The exact-optimal segmentation under the style's objective and limits."""
    limits = SegmentLimits(max_notes=style.max_segment_notes or None, max_beats=style.max_segment_beats or None)
    return segment_melody(melody, Objective(style.weights, style.v), "optimal", limits)


def plan_motion(melody: Melody, style: Style | None = None, segmentation: Segmentation | None = None) -> MotionPlan:
    """Plan every channel for a melody (segmented with the style unless a segmentation is given)."""
    style = style or Style()
    segmentation = segmentation or segment_with_style(melody, style)
    keys = plan_right_hand(melody, segmentation, style)
    duration = float(melody.onset_s[-1] + melody.sound_s[-1])
    right = right_hand_curves(keys, style, duration)
    sway = sway_curves(*sway_keys(melody, style.sway_min_beats))
    return MotionPlan(right, left_hand_curves(melody, style), sway, keys, segmentation, style, duration)


def plan_song(song: Song, style: Style | None = None, melody_track: int | str | None = None,
              rhythm_track: int | str | None = None) -> MotionPlan:
    """The performance of a whole song: its melody (the tracks as named, or chosen automatically) planned
    with the style."""
    return plan_motion(melody_of(song, melody_track, rhythm_track), style)


def left_hand_curves(melody: Melody, style: Style) -> Curves:
    """The left wrist's path (mm) for a melody."""
    assert (SMOOTH, HIT) == (0, 1)
    return keyframe_curves(*left_hand_keys(melody, style), EasingSet([easing(EASE_IN_OUT), easing(style.ease_to_beat)]))


def sway_curves(times: np.ndarray, angles: np.ndarray, kinds: np.ndarray) -> Curves:
    """The unit sway angle's path from its keys (times s, angles in [−1, 1], kinds RETURN / SWING)."""
    assert (RETURN, SWING) == (0, 1)
    easings = EasingSet([easing(EASE_IN_OUT), easing(EASE_OUT)])
    return keyframe_curves(times, np.asarray(angles)[:, None], kinds, easings)


def right_hand_curves(keys: RightHandKeys, style: Style, duration: float) -> Curves:
    """The right wrist's path (mm) through its keys, with the speed function of each curve."""
    easings = [None] * 4
    easings[UNIFORM] = easing(LINEAR)
    easings[TO_BEAT] = easing(style.ease_to_beat)
    easings[BEAT_TO_BEAT] = easing(style.ease_beat_to_beat)
    easings[AFTER_BEAT] = easing(style.ease_after_beat)
    if len(keys.times_s) == 1:  # one note: hold the key for its length
        points = np.repeat(keys.positions[:1, None, :], 4, axis=1)
        return Curves(points, keys.times_s[:1], np.array([max(duration, keys.times_s[0] + 1e-3)]),
                      np.array([UNIFORM]), EasingSet(easings))
    return Curves(keys.curve_points(), keys.times_s[:-1], keys.times_s[1:], keys.curve_kinds(), EasingSet(easings))
