"""The MotionPlan: every channel of the performance as timed curves, sampled vectorised at any times.

`plan_motion` is the paper's method (§5) at its core — segments, keys, Bézier paths and speed functions
of the right hand, the left hand's stretch and lift — and, as the style asks, the choreography around it
that dances the whole song (docs/motion.md): the groove fills the lead's long rests (`groove`), the
accents move to a slower metrical level on fast music (`meter`), loudness sizes the motion
(`dynamics`), the body moves on the meter (`body`), the left hand pulses in bars it would spend still
(`left_hand.with_pulse`) and silences breathe (`breath`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..music import Melody, Song, melody_of
from ..music.motif import repeated_passages
from ..music.phrase import phrase_ends
from ..music.texture import Texture, melody_texture, song_texture
from ..segment import Objective, Segmentation, SegmentLimits, segment_melody
from ..segment.paper import PAPER_MAX_ENTRIES
from ..style import Style
from . import body
from .breath import breath_keys, with_held_rests
from .curves import Curves
from .dynamics import motion_size, size_at
from .easing import LINEAR, EasingSet, easing
from .groove import is_lead_note, with_groove
from .keyframes import keyframe_curves
from .left_hand import HIT, SMOOTH, left_hand_keys, with_pulse
from .meter import accented_beats, thin_accents
from .right_hand import AFTER_BEAT, BEAT_TO_BEAT, TO_BEAT, UNIFORM, RightHandKeys, plan_right_hand

EASE_IN_OUT = (0.42, 0.0, 0.58, 1.0)  # smooth start and stop (left hand, body return)
EASE_OUT = (0.2, 0.6, 0.35, 1.0)  # quick start, gentle settle (body swing, Fig. 12)
HOLD_MAX_SHARE = 0.3  # a beat's hold takes at most this share of the curve after it


@dataclass(frozen=True)
class MotionFrames:
    """Samples of a plan: times (k,) s; right, left (k, 3) mm; waist_lean (side to side, vl5 about z;
    positive to the character's right), waist_yaw (twist about the vertical), head_pitch (positive nods
    down): (k,) degrees."""

    t: np.ndarray
    right: np.ndarray
    left: np.ndarray
    waist_lean: np.ndarray
    waist_yaw: np.ndarray
    head_pitch: np.ndarray


@dataclass(frozen=True)
class MotionPlan:
    """The performance: right and left wrist paths, the waist's lean and twist, the head's nod, a breath
    on both wrists, and the key events; `melody` is what the right hand danced (the lead line with any
    groove entries)."""

    right: Curves  # 3-D, mm
    left: Curves  # 3-D, mm
    waist: Curves  # 2-D, degrees: lean, twist
    head: Curves  # 1-D, degrees: nod
    breath: Curves  # 1-D, mm added to both wrists' height
    keys: RightHandKeys
    segmentation: Segmentation
    style: Style
    duration_s: float
    melody: Melody | None = None

    def sample(self, t: np.ndarray) -> MotionFrames:
        """Every channel at times t (seconds); before the start and after the end the pose holds."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        waist = self.waist.sample(t)
        right, left = self.right.sample(t), self.left.sample(t)
        breath = self.breath.sample(t)[:, 0]
        if np.any(breath):  # the breath never takes a wrist out of its reach
            right[:, 1] = np.clip(right[:, 1] + breath, *self.style.reach_y)
            left[:, 1] = np.clip(left[:, 1] + breath, *self.style.reach_y)
        return MotionFrames(t, right, left, waist[:, 0], waist[:, 1], self.head.sample(t)[:, 0])

    @property
    def key_times_s(self) -> np.ndarray:
        """Every time (s, sorted, unique) at which a channel has a key: the right hand's keys and the ends
        of its holds, and the segment starts of the other channels (profiled streaming plans its moves
        between these)."""
        return np.unique(np.concatenate([self.keys.times_s, self.right.t0, self.left.t0, self.waist.t0,
                                         self.head.t0, self.breath.t0]))

    @property
    def last_key_s(self) -> float:
        """When the last channel reaches its last key (s)."""
        return float(max(self.keys.times_s[-1], *(c.t1[-1] for c in (self.left, self.waist, self.head,
                                                                       self.breath))))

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
    """The segmentation under the style's objective and limits, by the style's method: the exact optimum,
    or the paper's interval DP (which stands down for the exact optimum beyond PAPER_MAX_ENTRIES entries:
    its table would not fit)."""
    limits = SegmentLimits(max_notes=style.max_segment_notes or None, max_beats=style.max_segment_beats or None)
    method = style.segmentation if len(melody) <= PAPER_MAX_ENTRIES else "optimal"
    return segment_melody(melody, Objective(style.weights, style.v), method, limits)


def dance_melody(melody: Melody, texture: Texture, style: Style) -> Melody:
    """What the right hand dances: the melody with groove entries in its long sounding rests, its accents
    at the style's metrical level, and its long silent rests held (the melody itself for the paper
    presets)."""
    return with_held_rests(thin_accents(with_groove(melody, texture, style), texture, style.min_accent_s), style)


def plan_motion(melody: Melody, style: Style | None = None, segmentation: Segmentation | None = None,
                texture: Texture | None = None) -> MotionPlan:
    """Plan every channel for a melody and the song's texture (`song_texture`; from the melody alone,
    in 4/4, when not given). The right hand dances `dance_melody`, segmented with the style unless a
    segmentation of that melody is given. The plan lasts as long as the texture (the song)."""
    style = style or Style()
    texture = texture or melody_texture(melody)
    melody = dance_melody(melody, texture, style)
    if segmentation is None:
        segmentation = segment_with_style(melody, style)
    elif segmentation.segments[-1].stop != len(melody):
        raise ValueError("the segmentation is not of the danced melody (see dance_melody)")
    size = motion_size(melody, texture, style)
    ends = phrase_ends(melody, is_lead_note(melody))
    passages = repeated_passages(melody, is_lead_note(melody)) if style.motif > 0 else []
    sides = body.bar_sides(texture, repeat_times(melody, passages))
    side = body.lean_side(texture, melody.onset_s, sides) if style.body_rhythm == "meter" else None
    keys = plan_right_hand(melody, segmentation, style, size=size, side=side, phrase_end=ends, passages=passages)
    duration = float(max(melody.onset_s[-1] + melody.sound_s[-1], texture.duration_s))
    accented, beat_size = beat_accents(texture, style)
    if style.body_rhythm == "meter":
        calm = settling_beats(melody, ends, texture) if style.settle > 0 else None
        waist, head = body.meter_body_keys(texture, accented, beat_size, style, sides, calm)
    else:
        waist, head = body.paper_body_keys(melody, style)
    left = with_pulse(left_hand_keys(melody, style, size, ends), texture, accented, beat_size, style)
    breath = keyframe_curves(*breath_keys(texture, style), EasingSet([easing(EASE_IN_OUT)]))
    channels = ChannelKeys(keys, left, waist, head, breath)
    return plan_from_keys(melody, segmentation, style, channels, duration,
                          texture.period_s[texture.beat_at(keys.times_s)])


KeyTrack = tuple[np.ndarray, np.ndarray, np.ndarray]  # (times s, positions or angles, kinds) of one channel


@dataclass(frozen=True)
class ChannelKeys:
    """Every channel's keys before they become curves: the right hand's; the left hand's (mm), the
    waist's and the head's (degrees) as KeyTracks; the breath's curve (None: still from the first note)."""

    right: RightHandKeys
    left: KeyTrack
    waist: KeyTrack
    head: KeyTrack
    breath: Curves | None = None


def beat_accents(texture: Texture, style: Style) -> tuple[np.ndarray, np.ndarray]:
    """The texture's accented beats (a mask, at the style's metrical level) and the motion's size on
    every beat: what the left hand's pulse and the body's meter both follow."""
    return accented_beats(texture, style.min_accent_s), size_at(texture, texture.start_s, style)


def plan_from_keys(melody: Melody, segmentation: Segmentation, style: Style, keys: ChannelKeys,
                   duration_s: float, beat_s: np.ndarray | float) -> MotionPlan:
    """The one assembly of a plan, offline (`plan_motion`) and live (`online.LivePlanner`): every
    channel's keys as its curves with the style's speed functions (`beat_s`: the beat's length at each
    right-hand key, or one for all: its beat holds)."""
    right = right_hand_curves(keys.right, style, duration_s, beat_s)
    breath = keys.breath if keys.breath is not None else still_curve(float(melody.onset_s[0]))
    return MotionPlan(right, left_hand_curves(*keys.left, style), body_curves(*keys.waist, style),
                      body_curves(*keys.head, style), breath, keys.right, segmentation, style, duration_s, melody)


def settling_beats(melody: Melody, ends: np.ndarray, texture: Texture) -> np.ndarray:
    """The texture's beats that fall after a phrase's last note begins and before the next note (a
    phrase settling), as a boolean mask."""
    calm = np.zeros(len(texture), dtype=bool)
    notes = np.flatnonzero(~melody.is_rest)
    following = np.append(melody.onset_s[notes[1:]], texture.duration_s)
    for i, until in zip(notes, following, strict=True):
        if ends[i]:
            calm |= (texture.start_s > melody.onset_s[i]) & (texture.start_s < until)
    return calm


def repeat_times(melody: Melody, passages: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[float, float, float]]:
    """Repeated passages (`music.motif.repeated_passages`, entry indices) as (first start s, repeat start
    s, length s), in their order."""
    return [(float(melody.onset_s[first[0]]), float(melody.onset_s[repeat[0]]),
             float(melody.onset_s[first[-1]] - melody.onset_s[first[0]])) for first, repeat in passages]


def plan_song(song: Song, style: Style | None = None, melody_track: int | str | None = None,
              rhythm_track: int | str | None = None) -> MotionPlan:
    """The performance of a whole song: its lead line (the tracks as named, or chosen automatically; one
    track throughout when the style's `lead_switch_bars` is 0) planned with the style and the texture of
    every track."""
    style = style or Style()
    melody = melody_of(song, melody_track, rhythm_track, switch_bars=style.lead_switch_bars)
    return plan_motion(melody, style, texture=song_texture(song))


def left_hand_curves(times: np.ndarray, positions: np.ndarray, kinds: np.ndarray, style: Style | None = None
                     ) -> Curves:
    """The left wrist's path (mm) through its keys (kinds SMOOTH or HIT, `left_hand`)."""
    assert (SMOOTH, HIT) == (0, 1)
    hit = (style or Style()).ease_to_beat
    return keyframe_curves(times, positions, kinds, EasingSet([easing(EASE_IN_OUT), easing(hit)]))


def body_curves(times: np.ndarray, angles: np.ndarray, kinds: np.ndarray, style: Style | None = None) -> Curves:
    """A body channel's path (degrees, (k, D) keys) with kinds RETURN, SWING or HIT (`body`)."""
    assert (body.RETURN, body.SWING, body.HIT) == (0, 1, 2)
    hit = (style or Style()).ease_to_beat
    easings = EasingSet([easing(EASE_IN_OUT), easing(EASE_OUT), easing(hit)])
    return keyframe_curves(times, np.asarray(angles).reshape(len(times), -1), kinds, easings)


def still_curve(t_s: float = 0.0, dimensions: int = 1) -> Curves:
    """A channel that stays at 0 (a plan without breath, for instance)."""
    return keyframe_curves(np.array([t_s]), np.zeros((1, dimensions)), np.zeros(1, dtype=np.int64),
                           EasingSet([easing(EASE_IN_OUT)]))


def right_hand_curves(keys: RightHandKeys, style: Style, duration: float, beat_s: np.ndarray | float = 0.0
                      ) -> Curves:
    """The right wrist's path (mm) through its keys, with the speed function of each curve. At a beat key
    the hand holds `hold_beats` beats (`beat_s`: the beat's length in s at each key, or one for all) —
    at most HOLD_MAX_SHARE of the curve after it — before the curve out of it starts."""
    easings = [None] * 4
    easings[UNIFORM] = easing(LINEAR)
    easings[TO_BEAT] = easing(style.ease_to_beat)
    easings[BEAT_TO_BEAT] = easing(style.ease_beat_to_beat)
    easings[AFTER_BEAT] = easing(style.ease_after_beat)
    if len(keys.times_s) == 1:  # one note: hold the key for its length
        points = np.repeat(keys.positions[:1, None, :], 4, axis=1)
        return Curves(points, keys.times_s[:1], np.array([max(duration, keys.times_s[0] + 1e-3)]),
                      np.array([UNIFORM]), EasingSet(easings))
    t0, t1 = keys.times_s[:-1], keys.times_s[1:]
    hold = np.where(keys.is_beat[:-1], style.hold_beats * np.broadcast_to(beat_s, keys.times_s.shape)[:-1], 0.0)
    t0 = t0 + np.minimum(hold, HOLD_MAX_SHARE * (t1 - t0))
    return Curves(keys.curve_points(), t0, t1, keys.curve_kinds(), EasingSet(easings))
