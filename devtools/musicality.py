"""What an audience sees of a performance: figures from the character's world-space motion.

The character is animated from the plan (`animate`, the same joint rotations the BVH holds) and every
figure is taken in the world frame: a wrist's path includes the torso's lean and twist under it.
Shared by bench/musicality.py and the tests, so both measure the same thing.

- coverage: share of the song's 1-s windows (a last one at least half in the song) in which notes sound
  during which the figure moves (a wrist
  faster than MOVING_MM_S or the waist or head turning faster than TURNING_DPS);
- body bars: share of the bars in which notes sound in which the waist or the head turns by more than
  BODY_DEG from its pose at the bar's start;
- left-hand bars: likewise, the left wrist moving more than LEFT_MM from where it was at the bar's start;
- loudness r: Pearson correlation of per-bar motion energy (the wrists' mean world speed) with per-bar
  loudness (the texture's), over sounding bars, on songs whose loudness varies: the quietest tenth of
  the bars at most VARYING_LOUDNESS of the loudest tenth's level (10th against 90th percentile) — a
  fade-in or fade-out alone does not make a song's loudness vary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from midi_dancer.planner.character.animation import Animation, animate, world_positions
from midi_dancer.planner.motion import MotionPlan
from midi_dancer.planner.music.texture import Texture

FPS = 50.0
MOVING_MM_S = 20.0
TURNING_DPS = 1.0
BODY_DEG = 1.0
LEFT_MM = 20.0
VARYING_LOUDNESS = 0.8


@dataclass(frozen=True)
class WorldMotion:
    """Sampled world-space motion: times (k,) s; wrist positions (k, 3) mm; waist and head orientations
    (k, 3, 3) in the world."""

    t: np.ndarray
    right: np.ndarray
    left: np.ndarray
    waist: np.ndarray
    head: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0 / FPS


def world_motion(plan: MotionPlan, duration_s: float, fps: float = FPS) -> WorldMotion:
    """The character performing `plan`, sampled at `fps` over `duration_s` seconds (the song's length:
    after the plan ends the figure holds its last pose)."""
    times = np.arange(0.0, duration_s, 1.0 / fps)
    animation: Animation = animate(plan, fps, times=times)
    positions = world_positions(animation)
    waist = animation.rotations["vl5"]
    head = np.einsum("kij,kjl->kil", waist, animation.rotations["skullbase"])
    return WorldMotion(times, positions["r_wrist"], positions["l_wrist"], np.asarray(waist), head)


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (degrees) between rotations a and b, (k, 3, 3) each (or one broadcast)."""
    trace = np.einsum("kij,kij->k", *np.broadcast_arrays(a, b))
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def speeds(motion: WorldMotion) -> dict[str, np.ndarray]:
    """Per frame (k,): each wrist's world speed (mm/s) and the waist's and head's turning speed (°/s)."""
    def linear(p: np.ndarray) -> np.ndarray:
        return np.append(np.linalg.norm(np.diff(p, axis=0), axis=1), 0.0) / motion.dt

    def angular(r: np.ndarray) -> np.ndarray:
        return np.append(_angle_between(r[1:], r[:-1]), 0.0) / motion.dt

    return {"right": linear(motion.right), "left": linear(motion.left), "waist": angular(motion.waist),
            "head": angular(motion.head)}


def coverage(motion: WorldMotion, texture: Texture) -> float:
    """Share of the sounding 1-s windows during which the figure moves."""
    s = speeds(motion)
    moving = ((s["right"] > MOVING_MM_S) | (s["left"] > MOVING_MM_S) | (s["waist"] > TURNING_DPS)
              | (s["head"] > TURNING_DPS))
    window = np.floor(motion.t).astype(int)
    count = int(np.floor(texture.duration_s + 0.5))  # (a last window counts when half of it is in the song)
    sounding = np.zeros(count, dtype=bool)
    beat_windows = np.floor(texture.start_s[texture.sounding]).astype(int)
    ends = np.floor(texture.start_s[texture.sounding] + texture.period_s[texture.sounding] - 1e-9).astype(int)
    for a, b in zip(beat_windows, ends, strict=True):
        sounding[a : min(b, count - 1) + 1] = True
    moved = np.zeros(count, dtype=bool)
    np.logical_or.at(moved, np.minimum(window, count - 1), moving)
    return float(moved[sounding].mean()) if sounding.any() else 1.0


def bar_figures(motion: WorldMotion, texture: Texture) -> dict[str, float]:
    """Body bars and left-hand bars (shares of the sounding bars), and the loudness correlation (None when
    the song's loudness does not vary)."""
    bars = np.unique(texture.bar[texture.sounding])
    body, left, energy, loud = [], [], [], []
    s = speeds(motion)
    wrist_speed = (s["right"] + s["left"]) / 2
    for b in bars:
        beats = np.flatnonzero(texture.bar == b)
        t0 = texture.start_s[beats[0]]
        t1 = texture.start_s[beats[-1]] + texture.period_s[beats[-1]]
        frames = np.flatnonzero((motion.t >= t0) & (motion.t < t1))
        if len(frames) < 2:
            continue
        turn = max(_angle_between(motion.waist[frames], motion.waist[frames[:1]]).max(),
                   _angle_between(motion.head[frames], motion.head[frames[:1]]).max())
        body.append(turn > BODY_DEG)
        left.append(np.linalg.norm(motion.left[frames] - motion.left[frames[0]], axis=1).max() > LEFT_MM)
        energy.append(float(wrist_speed[frames].mean()))
        sounding = beats[texture.sounding[beats]]
        loud.append(float(np.average(texture.loudness[sounding], weights=texture.period_s[sounding])))
    loud_a, energy_a = np.array(loud), np.array(energy)
    varies = len(loud_a) > 2 and np.percentile(loud_a, 10) <= VARYING_LOUDNESS * np.percentile(loud_a, 90)
    r = float(np.corrcoef(energy_a, loud_a)[0, 1]) if varies and energy_a.std() > 0 else None
    return {"body_bars": float(np.mean(body)) if body else 1.0, "left_bars": float(np.mean(left)) if left else 1.0,
            "loudness_r": r}


def musicality(plan: MotionPlan, texture: Texture) -> dict[str, float | None]:
    """Every figure of one performance (see the module docstring), plus the plan's length against the song's."""
    motion = world_motion(plan, texture.duration_s)
    return {"coverage": coverage(motion, texture), **bar_figures(motion, texture),
            "plan_s": round(plan.duration_s, 2), "song_s": round(texture.duration_s, 2)}


def dynamics_midi(kind: str, bars: int = 24, bpm: float = 100.0, tpq: int = 480):
    """A test song whose loudness swells and fades (real songs are mostly flat): a melody, a bass and
    chords in 4/4 for `bars` bars; `kind` "velocity" ramps note velocities 25 → 120 → 25, "expression"
    keeps velocity 100 and ramps CC11 likewise (every beat)."""
    import mido

    total = bars * 4
    level = 25 + 95 * (1 - np.abs(np.linspace(-1, 1, total)))  # per beat
    tune = [0, 2, 4, 5, 7, 5, 4, 2, 0, 4, 7, 12, 7, 4, 2, 0]

    def track(channel: int, program: int, parts) -> mido.MidiTrack:
        events = []
        for beat, pitch, length in parts:
            v = int(level[int(beat)]) if kind == "velocity" else 100
            events.append((round(beat * tpq), 1, mido.Message("note_on", channel=channel, note=pitch, velocity=v)))
            events.append((round((beat + length) * tpq), 0, mido.Message("note_off", channel=channel, note=pitch)))
        if kind == "expression":
            events += [(b * tpq, 0, mido.Message("control_change", channel=channel, control=11,
                                                 value=int(level[b]))) for b in range(total)]
        events.sort(key=lambda e: (e[0], e[1]))
        out = mido.MidiTrack([mido.Message("program_change", channel=channel, program=program, time=0)])
        now = 0
        for tick, _, msg in events:
            out.append(msg.copy(time=tick - now))
            now = tick
        return out

    melody = [(b + h / 2, 72 + tune[(2 * b + h) % 16], 0.45) for b in range(total) for h in (0, 1)]
    bass = [(b, 36 + (0, 5, 7, 5)[(b // 4) % 4], 0.9) for b in range(total)]
    chords = [(b, 60 + p + (0, 5, 7, 5)[(b // 4) % 4], 1.8) for b in range(0, total, 2) for p in (0, 4, 7)]
    midi = mido.MidiFile(type=1, ticks_per_beat=tpq)
    conductor = mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(bpm), time=0),
                                mido.MetaMessage("time_signature", numerator=4, denominator=4, time=0)])
    midi.tracks.extend([conductor, track(0, 73, melody), track(1, 33, bass), track(2, 0, chords)])
    return midi
