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

import functools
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

    @functools.cached_property
    def speeds(self) -> dict[str, np.ndarray]:
        """Per frame (k,): each wrist's world speed (mm/s) and the waist's and head's turning speed (°/s);
        worked out once (every figure reads them)."""
        def linear(p: np.ndarray) -> np.ndarray:
            return np.append(np.linalg.norm(np.diff(p, axis=0), axis=1), 0.0) / self.dt

        def angular(r: np.ndarray) -> np.ndarray:
            return np.append(_angle_between(r[1:], r[:-1]), 0.0) / self.dt

        return {"right": linear(self.right), "left": linear(self.left), "waist": angular(self.waist),
                "head": angular(self.head)}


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


def coverage(motion: WorldMotion, texture: Texture) -> float:
    """Share of the sounding 1-s windows during which the figure moves."""
    s = motion.speeds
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
    s = motion.speeds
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
    """Every figure of one performance (see the module docstring and `readability`), plus the plan's length
    against the song's."""
    motion = world_motion(plan, texture.duration_s)
    return {"coverage": coverage(motion, texture), **bar_figures(motion, texture),
            **readability(plan, texture, motion),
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


# ---- readability of the melody, the beat and the phrase (issue "Make the melody … readable") --------------
VALLEY_S = 0.05  # a beat's valley must lie within ±50 ms of its onset
APPROACH_S = 0.25  # … and be this deep against the speed within ±0.25 s
VALLEY_DEPTH = 0.25  # the valley's speed at most this share of the surrounding peak
HOLD_SHARE = 0.1  # a hold: the speed stays under this share of the surrounding peak
MOTIF_NOTES = 8
MOTIF_MM = 15.0  # two occurrences draw the same shape when their keys differ by less (RMS, mm)


def _valleys(t: np.ndarray, speed: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each time in `at`: whether the speed has a clear valley within ±VALLEY_S, and how long (s) it
    holds under HOLD_SHARE of the surrounding peak there (0 without a valley)."""
    dt = float(t[1] - t[0])
    has, hold = np.zeros(len(at), dtype=bool), np.zeros(len(at))
    for n, a in enumerate(at):
        near = np.flatnonzero(np.abs(t - a) <= VALLEY_S + 1e-9)
        around = np.flatnonzero(np.abs(t - a) <= APPROACH_S)
        if len(near) == 0 or len(around) == 0:
            continue
        peak = speed[around].max()
        k = near[np.argmin(speed[near])]
        if peak <= 0 or speed[k] > VALLEY_DEPTH * peak:
            continue
        has[n] = True
        low = speed <= HOLD_SHARE * peak
        if low[k]:
            left = k
            while left > 0 and low[left - 1]:
                left -= 1
            right = k
            while right < len(t) - 1 and low[right + 1]:
                right += 1
            hold[n] = (right - left + 1) * dt
    return has, hold


def readability(plan: MotionPlan, texture: Texture, motion: WorldMotion | None = None,
                workspace_scale: float = 0.385, melody=None) -> dict[str, float | None]:
    """What an audience can read of the melody (the lead's notes, not the groove), in world space:
    pitch_r — r(right wrist height, absolute pitch) at the notes' onsets; boundary_steps — share of steps
    between segments whose height moves the way the pitch does; beat_valleys — share of beat notes with a
    clear speed valley of the right wrist within ±50 ms; false_accents — the same at non-beat notes, and
    chance — at random sounding times; hold_ms — median hold at the beats; motif_consistency — share of
    repeats of an 8-note motif (same intervals and rhythm) whose world positions draw the first
    occurrence's shape (up to translation and a mirror in x), and motif_consistency_torso — the same in
    the torso's frame (the plan's keys: the figure without the body's lean under it); octave_mm_rig —
    wrist height per octave on a rig of `workspace_scale` (upper-body-8's)."""
    from midi_dancer.planner.motion.groove import is_lead_note

    motion = motion or world_motion(plan, texture.duration_s)
    melody = getattr(plan, "melody", None) or melody  # (`melody`: for plans that do not carry theirs)
    lead = is_lead_note(melody)
    t, speed = motion.t, motion.speeds["right"]
    height = np.interp(melody.onset_s, t, motion.right[:, 1])
    out: dict[str, float | None] = {}
    if lead.sum() > 2 and np.ptp(melody.pitch[lead]) > 0:
        out["pitch_r"] = float(np.corrcoef(height[lead], melody.pitch[lead])[0, 1])
        slope = np.polyfit(melody.pitch[lead], height[lead], 1)[0]
        out["octave_mm_rig"] = float(12 * slope * workspace_scale)
    seg = plan.keys.segment
    index = np.flatnonzero(lead)
    steps = [(i, j) for i, j in zip(index[:-1], index[1:], strict=True)
             if seg[i] != seg[j] and melody.pitch[i] != melody.pitch[j]]
    if steps:
        agree = [np.sign(height[j] - height[i]) == np.sign(melody.pitch[j] - melody.pitch[i]) for i, j in steps]
        out["boundary_steps"] = float(np.mean(agree))
    beat = lead & melody.is_beat
    has, hold = _valleys(t, speed, melody.onset_s[beat])
    out["beat_valleys"] = float(has.mean()) if len(has) else None
    out["hold_ms"] = float(np.median(hold[has]) * 1000) if has.any() else None
    off = lead & ~melody.is_beat
    false, _ = _valleys(t, speed, melody.onset_s[off])
    out["false_accents"] = float(false.mean()) if len(false) else None
    rng = np.random.default_rng(0)
    sounding = texture.start_s[texture.sounding]
    random_t = rng.choice(sounding, 400) + rng.random(400) * texture.period_s[texture.sounding][0]
    chance, _ = _valleys(t, speed, random_t)
    out["chance"] = float(chance.mean())
    world = np.stack([np.interp(melody.onset_s, motion.t, motion.right[:, k]) for k in range(3)], axis=1)
    out["motif_consistency"] = _motif_consistency(melody, lead, world)
    out["motif_consistency_torso"] = _motif_consistency(melody, lead, plan.keys.positions)
    return out


def _rms(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def _motif_consistency(melody, lead: np.ndarray, positions: np.ndarray) -> float | None:
    """Share of motif repeats (music.motif: the same 8 intervals and rhythm) whose wrist positions at the
    notes' onsets (`positions`, one row per entry) draw the first occurrence's shape within MOTIF_MM RMS,
    up to translation and a mirror in x."""
    from midi_dancer.planner.music.motif import motif_groups

    same = []
    for occurrences in motif_groups(melody, lead, MOTIF_NOTES):
        first = positions[occurrences[0]] - positions[occurrences[0][0]]
        for repeat in occurrences[1:]:
            other = positions[repeat] - positions[repeat[0]]
            mirrored = other * np.array([-1.0, 1.0, 1.0])
            same.append(min(_rms(other - first), _rms(mirrored - first)) < MOTIF_MM)
    return float(np.mean(same)) if same else None
