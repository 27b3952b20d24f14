"""Automatic track choice: score every track as melody, bass, drums or accompaniment.

Cues (see docs/music.md): channel 10 means drums; track names (melody, lead, vocal, bass, drum...);
General MIDI program families (32–39 bass; reeds, pipes, brass, violin and synth leads carry melodies;
pads and guitars accompany); and statistics normalised within the file — register (rank of the mean
pitch), polyphony, how much of the song the track covers, and how stepwise its top line moves.
Each role score is a weighted sum of cues in [0, 1]; the role guess is the highest score.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .song import BEAT_CARRYING_DRUMS, Song, Track

ROLES = ("melody", "bass", "drums", "accompaniment")

_NAME_CUES = {
    "melody": re.compile(r"melod|lead|vocal|voice|voz|solo|sopran|sing|tune|theme", re.I),
    "bass": re.compile(r"\bbass\b|\bbas\b|basso\b|bajo|contrabass|\blh bass", re.I),
    "drums": re.compile(r"drum|perc|kit\b|slagverk|schlag|batter|rhythm kit", re.I),
    "accompaniment": re.compile(r"chord|pad|accomp|comp\b|harmon|string|alto|tenor|\blh\b|left|organ|guitar", re.I),
}

_GM_FAMILIES = (
    "piano", "chromatic percussion", "organ", "guitar", "bass", "strings", "ensemble", "brass",
    "reed", "pipe", "synth lead", "synth pad", "synth effects", "ethnic", "percussive", "sound effects",
)


def gm_family(program: int | None) -> str:
    """The General MIDI family name of a program number 0–127 ('' when unknown)."""
    return _GM_FAMILIES[program // 8] if program is not None and 0 <= program < 128 else ""


def _program_cues(program: int | None) -> dict[str, float]:
    """How strongly a GM program suggests each role, in [0, 1]."""
    if program is None:
        return {"melody": 0.0, "bass": 0.0, "accompaniment": 0.0}
    lead = 40 <= program <= 41 or 56 <= program <= 87 and program not in (61, 62, 63)  # not brass sections
    bass = 32 <= program <= 39 or program in (43, 58)  # basses, contrabass, tuba
    accompaniment = (
        16 <= program <= 31 or 44 <= program <= 55 or 88 <= program <= 103 or program in (61, 62, 63)
    )
    return {"melody": float(lead and not bass), "bass": float(bass), "accompaniment": float(accompaniment)}


@dataclass(frozen=True)
class TrackRoles:
    """Role scores of one track (higher is more likely), and the best guess."""

    track: Track
    scores: dict[str, float]

    @property
    def guess(self) -> str:
        return max(self.scores, key=self.scores.__getitem__)


def _rank(values: np.ndarray) -> np.ndarray:
    """Rank of each value scaled to [0, 1] (0 = lowest; equal values share their mean rank); 0.5 for a
    single value."""
    if len(values) == 1:
        return np.array([0.5])
    ordered = np.sort(values)
    low = np.searchsorted(ordered, values, side="left")
    high = np.searchsorted(ordered, values, side="right") - 1
    return (low + high) / 2 / (len(values) - 1)


def _stepwise(track: Track) -> float:
    """1 when the top line moves by small steps (≤ 2 semitones on average), 0 at ≥ 9 semitones."""
    notes = track.notes
    if len(notes) < 2:
        return 0.0
    starts = notes.start_tick
    first = np.concatenate([[True], starts[1:] != starts[:-1]])  # sorted highest-first per onset
    top = notes.pitch[first]
    if len(top) < 2:
        return 0.0
    mean_leap = float(np.mean(np.abs(np.diff(top))))
    return float(np.clip((9.0 - mean_leap) / 7.0, 0.0, 1.0))


def score_tracks(song: Song) -> list[TrackRoles]:
    """Role scores for every track that has notes, in track order."""
    tracks = list(song.note_tracks)
    pitched = [t for t in tracks if not t.is_drum]
    means = np.array([t.pitch_mean for t in pitched]) if pitched else np.zeros(0)
    register = dict(zip((t.index for t in pitched), _rank(means) if len(means) else [], strict=True))
    max_count = max(t.note_count for t in tracks)
    max_occupation = max(t.occupation for t in tracks) or 1.0
    out = []
    for t in tracks:
        names = {role: float(bool(rx.search(t.name))) for role, rx in _NAME_CUES.items()}
        if t.is_drum:
            scores = {"melody": 0.0, "bass": 0.0, "drums": 1.0 + 0.2 * names["drums"], "accompaniment": 0.0}
            out.append(TrackRoles(t, scores))
            continue
        prog = _program_cues(t.program)
        high = register[t.index]
        mono = 1.0 - t.polyphony
        cover = t.occupation / max_occupation
        count = t.note_count / max_count
        step = _stepwise(t)
        mean = float(t.pitch_mean or 0.0)
        low_pitch = float(np.clip((55.0 - mean) / 15.0, 0.0, 1.0))  # 1 at mean ≤ C2+, 0 at ≥ G3
        high_pitch = float(np.clip((mean - 52.0) / 16.0, 0.0, 1.0))  # 0 at ≤ E3, 1 at ≥ G#4
        scores = {
            "melody": (
                0.30 * high + 0.20 * high_pitch + 0.20 * mono + 0.10 * cover + 0.05 * count + 0.10 * step
                + 0.35 * names["melody"] + 0.20 * prog["melody"]
                - 0.40 * (names["bass"] + prog["bass"]) - 0.15 * prog["accompaniment"]
                - 0.25 * names["accompaniment"] - 0.3 * names["drums"]
            ),
            "bass": (
                0.25 * (1.0 - high) + 0.35 * low_pitch + 0.10 * mono
                + 0.45 * names["bass"] + 0.45 * prog["bass"] - 0.2 * names["melody"]
            ),
            "drums": 0.4 * names["drums"] * float(t.notes.pitch.max() - t.notes.pitch.min() < 24),
            "accompaniment": (
                0.35 * t.polyphony + 0.15 * (1.0 - abs(high - 0.5) * 2) + 0.20 * prog["accompaniment"]
                + 0.25 * names["accompaniment"] + 0.1
            ),
        }
        out.append(TrackRoles(t, {k: round(float(v), 4) for k, v in scores.items()}))
    return out


def choose_melody_track(roles: list[TrackRoles]) -> Track:
    """The pitched track with the highest melody score."""
    pitched = [r for r in roles if not r.track.is_drum] or roles
    return max(pitched, key=lambda r: r.scores["melody"]).track


def choose_rhythm_track(roles: list[TrackRoles], melody: Track) -> Track | None:
    """The drum track with the most beat-carrying hits, or None (then the beat grid gives the beats)."""
    drums = [r.track for r in roles if r.guess == "drums" and r.track.is_drum and r.track is not melody]
    if not drums:
        return None
    carrying = [int(np.isin(t.notes.pitch, BEAT_CARRYING_DRUMS).sum()) for t in drums]
    return drums[int(np.argmax(carrying))] if max(carrying) else max(drums, key=lambda t: t.note_count)
