"""MIDI file → `Song`: tracks with their notes, the tempo map, time signatures and the beat grid.

Every note carries its onset and end in ticks, seconds and beats (see `timing` for what a beat is).
Damaged or unusable files raise `SongError` naming the file and the problem.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import mido
import mido.midifiles.meta as mido_meta
import mido.midifiles.midifiles as mido_reader
import numpy as np

from ..errors import SongError
from ..inputs import printable, regular_file_problem
from .timing import MAX_BPM, MIN_BPM, BeatGrid, MeterMap, TempoMap, TimeSignature

DRUM_CHANNEL = 9  # MIDI channel 10, counted from 0
BEAT_CARRYING_DRUMS = (35, 36, 38, 40)  # GM kick (acoustic, bass drum 1) and snare (acoustic, electric)
MAX_SONG_SECONDS = 6 * 3600.0  # longer than this is a broken file, not a song
MAX_MIDI_FILE_BYTES = 8 << 20  # 8 MiB: mido keeps ~0.2 kB per event, so this stays near 0.5 GB at worst
MAX_NOTES = 500_000  # a four-hour orchestral file has ~100k; the planner keeps a few arrays per note
MAX_DENOMINATOR = 64  # time signatures x/128 and beyond are broken events (a beat would be a 128th note)
VOLUME, EXPRESSION = 7, 11  # the control changes that set a channel's loudness (CC7 volume, CC11 expression)
CONTROL_DEFAULTS = {VOLUME: 100, EXPRESSION: 127}  # General MIDI's values before any control change
# Channel events as (tick, value) lists: program changes under the channel, VOLUME and EXPRESSION
# changes under (channel, controller).
ChannelEvents = dict[int | tuple[int, int], list[tuple[int, int]]]


@dataclass(frozen=True)
class NoteArray:
    """The notes of one track as parallel arrays, sorted by onset (then pitch, highest first).

    pitch: MIDI note number; velocity: 1–127; channel: 0–15; start/end in ticks, seconds and beats;
    level: the channel's volume × expression (CC7/127 · CC11/127, in [0, 1]) at the note's onset.
    """

    pitch: np.ndarray
    velocity: np.ndarray
    channel: np.ndarray
    start_tick: np.ndarray
    end_tick: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    start_beat: np.ndarray
    end_beat: np.ndarray
    level: np.ndarray

    def __len__(self) -> int:
        return len(self.pitch)

    def take(self, mask_or_index: np.ndarray) -> NoteArray:
        """A subset of the notes (boolean mask or index array), order kept."""
        return NoteArray(**{name: getattr(self, name)[mask_or_index] for name in self.__dataclass_fields__})


@dataclass(frozen=True)
class Track:
    """One track of the file with its notes and summary statistics."""

    index: int
    name: str
    channels: tuple[int, ...]
    program: int | None  # General MIDI program 0–127 of the track's main channel, None if never set
    notes: NoteArray
    is_drum: bool
    polyphony: float  # fraction of sounding time with two or more notes sounding
    occupation: float  # fraction of the song's duration with at least one note sounding

    @property
    def note_count(self) -> int:
        return len(self.notes)

    @property
    def pitch_min(self) -> int | None:
        return int(self.notes.pitch.min()) if len(self.notes) else None

    @property
    def pitch_max(self) -> int | None:
        return int(self.notes.pitch.max()) if len(self.notes) else None

    @property
    def pitch_mean(self) -> float | None:
        return float(self.notes.pitch.mean()) if len(self.notes) else None

    def label(self) -> str:
        return f"track {self.index}" + (f" ({self.name!r})" if self.name else "")


@dataclass(frozen=True)
class Song:
    """A loaded MIDI song. `tracks` holds every track of the file, with or without notes (a type-0 file's
    one track split into one track per channel that has notes)."""

    source: str
    midi_type: int
    ticks_per_quarter: int
    tracks: tuple[Track, ...]
    tempo: TempoMap
    meter: MeterMap
    grid: BeatGrid
    end_tick: int
    duration_s: float
    duration_beats: float
    time_signatures: tuple[TimeSignature, ...] = field(default=())
    warnings: tuple[str, ...] = field(default=())  # what was skipped while reading (broken meta events)

    def seconds_at_beats(self, beats: np.ndarray) -> np.ndarray:
        """Seconds from the song's start at the given beats (vectorised: the meter, then the tempo map)."""
        return self.tempo.seconds(self.meter.ticks(beats))

    @property
    def note_tracks(self) -> tuple[Track, ...]:
        """The tracks that have notes."""
        return tuple(t for t in self.tracks if t.note_count)

    def track(self, key: int | str) -> Track:
        """A track by index (int, or a string of digits) or by name (exact, then case-insensitive)."""
        if isinstance(key, str) and key.strip().lstrip("-").isdigit():
            key = int(key)
        if isinstance(key, int):
            if 0 <= key < len(self.tracks):
                return self.tracks[key]
            raise SongError(self.source, f"no track {key} (the file has tracks 0–{len(self.tracks) - 1})")
        for match in (lambda t: t.name == key, lambda t: t.name.strip().lower() == key.strip().lower()):
            found = [t for t in self.tracks if match(t)]
            if len(found) == 1:
                return found[0]
            if len(found) > 1:
                indexes = ", ".join(str(t.index) for t in found)
                raise SongError(self.source, f"track name {key!r} is ambiguous (tracks {indexes}); use an index")
        names = ", ".join(repr(t.name) for t in self.note_tracks if t.name) or "none"
        raise SongError(self.source, f"no track named {key!r} (names: {names})")


def load_song(path: str | PathLike[str]) -> Song:
    """Read a MIDI file into a `Song`. Raises `SongError` for anything unusable; what was skipped is in
    `Song.warnings`."""
    warnings: list[str] = []
    return song_from_midi(read_midi(path, warnings), str(path), warnings)


def read_midi(path: str | PathLike[str], warnings: list[str] | None = None) -> mido.MidiFile:
    """Read a MIDI file with mido. Raises `SongError` naming the file when it cannot be read; a broken
    meta event (a key signature with 20 sharps, a time signature cut short) is skipped and described in
    `warnings` — the notes still load."""
    source = str(path)
    problem = regular_file_problem(path)
    if problem is None and (size := Path(path).stat().st_size) > MAX_MIDI_FILE_BYTES:
        problem = (f"is {size / 2**20:.0f} MiB; MIDI files above {MAX_MIDI_FILE_BYTES >> 20} MiB are not read "
                   "(docs/music.md)")
    if problem:
        raise SongError(source, problem)
    try:
        with lenient_meta_events(warnings if warnings is not None else []):
            midi = mido.MidiFile(path, clip=True)
    except Exception as exc:  # mido raises many types for damaged files (see docs/music.md)
        raise SongError(source, f"not a readable MIDI file ({_describe(exc)})") from exc
    return midi


_MIDO_READER_LOCK = threading.Lock()


@contextlib.contextmanager
def lenient_meta_events(warnings: list[str]):
    """Meanwhile, mido's reader keeps a meta event it cannot decode as an unknown one (and says so in
    `warnings`) instead of refusing the whole file. mido has no option for it: its reader's
    `build_meta_message` is wrapped for the duration (one reader at a time)."""
    original = mido_reader.build_meta_message

    def build(meta_type: int, data: bytes, delta: int = 0) -> mido.MetaMessage:
        try:
            return original(meta_type, data, delta)
        except Exception as exc:  # noqa: BLE001 - KeySignatureError, IndexError for short data, ...
            spec = mido_meta._META_SPECS.get(meta_type)
            kind = spec.type.replace("_", " ") if spec else f"meta event 0x{meta_type:02x}"
            warnings.append(f"a broken {kind} event was skipped ({_describe(exc)})")
            return mido_meta.UnknownMetaMessage(meta_type, data, time=delta)

    with _MIDO_READER_LOCK:
        mido_reader.build_meta_message = build
        try:
            yield
        finally:
            mido_reader.build_meta_message = original


def _describe(exc: Exception) -> str:
    text = str(exc).strip()
    if isinstance(exc, EOFError):
        return "file is truncated"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def song_from_midi(midi: mido.MidiFile, source: str = "<midi>", warnings: Sequence[str] = ()) -> Song:
    """Build a `Song` from an in-memory `mido.MidiFile`; `source` names it in errors; `warnings` (from
    reading it) are kept, with what is skipped here added."""
    if midi.type not in (0, 1):
        kind = "type 2 (independent sequences)" if midi.type == 2 else f"unknown type {midi.type}"
        raise SongError(source, f"MIDI file of {kind} is not supported; use type 0 or 1")
    tpq = int(midi.ticks_per_beat)
    if tpq <= 0:
        raise SongError(source, "SMPTE time division is not supported; the file must count ticks per beat")

    tempo_changes: list[tuple[int, int]] = []
    signatures: list[TimeSignature] = []
    raw_tracks: list[tuple[str, dict[str, list[int]], ChannelEvents, int]] = []
    warnings = list(warnings)
    end_tick = notes_read = 0
    for track in midi.tracks:
        name, notes, programs, last_tick = _read_track(track, tempo_changes, signatures, warnings)
        raw_tracks.append((name, notes, programs, last_tick))
        end_tick = max(end_tick, last_tick)
        notes_read += len(notes["pitch"])
        if notes_read > MAX_NOTES:
            raise SongError(source, f"more than {MAX_NOTES} notes; the planner does not take songs this dense")

    for _tick, tempo in tempo_changes:
        bpm = 60e6 / tempo if tempo > 0 else float("inf")
        if not MIN_BPM <= bpm <= MAX_BPM:
            raise SongError(source, f"absurd tempo {bpm:.3g} bpm (set_tempo {tempo} µs per quarter)")
    tempo_map = TempoMap.from_changes(tpq, tempo_changes)
    meter = MeterMap.from_signatures(tpq, signatures)
    duration_s = float(tempo_map.seconds(end_tick))
    if duration_s > MAX_SONG_SECONDS:
        raise SongError(source, f"song lasts {duration_s / 3600:.1f} hours; the file is probably broken")

    if midi.type == 0:
        raw_tracks = _split_by_channel(raw_tracks)
    all_programs: ChannelEvents = {}  # every track's: a channel's state is shared by the tracks
    for _, _, programs, _ in raw_tracks:
        for key, changes in programs.items():
            all_programs.setdefault(key, []).extend(changes)
    tracks = tuple(
        _build_track(i, name, notes, all_programs, tempo_map, meter, end_tick)
        for i, (name, notes, _, _) in enumerate(raw_tracks)
    )
    if not any(t.note_count for t in tracks):
        raise SongError(source, "the file has no notes")
    if end_tick <= 0:
        raise SongError(source, "the song has no length: every note starts and ends at tick 0")
    return Song(
        source=source,
        midi_type=midi.type,
        ticks_per_quarter=tpq,
        tracks=tracks,
        tempo=tempo_map,
        meter=meter,
        grid=BeatGrid.build(tempo_map, meter, end_tick),
        end_tick=end_tick,
        duration_s=duration_s,
        duration_beats=float(meter.beats(end_tick)),
        time_signatures=meter.signatures,
        warnings=tuple(warnings),
    )


def _read_track(
    track: mido.MidiTrack,
    tempo_changes: list[tuple[int, int]],
    signatures: list[TimeSignature],
    warnings: list[str],
) -> tuple[str, dict[str, list[int]], ChannelEvents, int]:
    """One pass over a track: its notes (as columns), program changes, and global tempo/meter events."""
    name = ""
    cols: dict[str, list[int]] = {k: [] for k in ("pitch", "velocity", "channel", "start", "end")}
    programs: ChannelEvents = {}
    sounding: dict[tuple[int, int], list[tuple[int, int]]] = {}  # (channel, pitch) → [(start, velocity)]
    tick = 0

    def close(key: tuple[int, int], end: int) -> None:
        start, velocity = sounding[key].pop(0)
        if not sounding[key]:
            del sounding[key]
        for col, value in zip(cols.values(), (key[1], velocity, key[0], start, end), strict=True):
            col.append(value)

    for msg in track:
        tick += int(msg.time)
        kind = msg.type
        if kind == "note_on" and msg.velocity > 0:
            key = (msg.channel, msg.note)
            if key in sounding:  # re-struck while sounding: the old note ends here
                close(key, tick)
            sounding.setdefault(key, []).append((tick, msg.velocity))
        elif kind in ("note_off", "note_on"):
            key = (msg.channel, msg.note)
            if key in sounding:
                close(key, tick)
        elif kind == "program_change":
            programs.setdefault(msg.channel, []).append((tick, msg.program))
        elif kind == "control_change" and msg.control in CONTROL_DEFAULTS:
            programs.setdefault((msg.channel, msg.control), []).append((tick, msg.value))
        elif kind == "set_tempo":
            tempo_changes.append((tick, msg.tempo))
        elif kind == "time_signature":
            if msg.numerator > 0 and 0 < msg.denominator <= MAX_DENOMINATOR:
                signatures.append(TimeSignature(tick, msg.numerator, msg.denominator))
            else:
                shown = msg.denominator if msg.denominator < 2**20 else f"2^{msg.denominator.bit_length() - 1}"
                warnings.append(f"time signature {msg.numerator}/{shown} at tick {tick} was skipped "
                                f"(the numerator must be ≥ 1 and the denominator at most {MAX_DENOMINATOR})")
        elif kind == "track_name" and not name:
            name = printable(str(msg.name).strip())  # it reaches terminals: no escape sequences
    for key in list(sounding):  # notes never released end with the track
        while key in sounding:
            close(key, tick)
    return name, cols, programs, tick


def _split_by_channel(raw_tracks: list) -> list:
    """A type-0 file's one track as one track per channel that has notes (named "<name> ch N", or
    "channel N"; N counted from 1), so that track choice sees the parts apart — a guitar's chords on
    channel 2 no longer leak into the melody of channel 1. A single-channel track stays as it is."""
    out = []
    for name, notes, programs, last_tick in raw_tracks:
        channels = sorted(set(notes["channel"]))
        if len(channels) <= 1:
            out.append((name, notes, programs, last_tick))
            continue
        channel = np.array(notes["channel"])
        for c in channels:
            mine = np.flatnonzero(channel == c)
            part = {key: [values[i] for i in mine] for key, values in notes.items()}
            label = f"{name} ch {c + 1}" if name else f"channel {c + 1}"
            out.append((label, part, programs, last_tick))
    return out


def _build_track(
    index: int,
    name: str,
    cols: dict[str, list[int]],
    programs: ChannelEvents,
    tempo: TempoMap,
    meter: MeterMap,
    song_end_tick: int,
) -> Track:
    pitch = np.array(cols["pitch"], dtype=np.int64)
    start = np.array(cols["start"], dtype=np.int64)
    end = np.maximum(np.array(cols["end"], dtype=np.int64), start)
    channel = np.array(cols["channel"], dtype=np.int64)
    order = np.lexsort((-pitch, start))
    start, end, pitch, channel = start[order], end[order], pitch[order], channel[order]
    velocity = np.array(cols["velocity"], dtype=np.int64)[order]
    notes = NoteArray(
        pitch=pitch,
        velocity=velocity,
        channel=channel,
        start_tick=start,
        end_tick=end,
        start_s=tempo.seconds(start),
        end_s=tempo.seconds(end),
        start_beat=meter.beats(start),
        end_beat=meter.beats(end),
        level=_levels(channel, start, programs),
    )
    channels = tuple(int(c) for c in np.unique(channel))
    is_drum = bool(len(channel)) and float(np.mean(channel == DRUM_CHANNEL)) >= 0.5
    program = None
    if len(channel) and not is_drum:
        main = int(np.bincount(channel).argmax())
        first_note = int(start[channel == main].min())
        changes = sorted(programs.get(main, []))
        before = [p for t, p in changes if t <= first_note]
        program = before[-1] if before else (changes[0][1] if changes else None)
    polyphony, occupation = _sounding_stats(start, end, song_end_tick)
    return Track(index, name, channels, program, notes, is_drum, polyphony, occupation)


def _levels(channel: np.ndarray, start: np.ndarray, controls: ChannelEvents) -> np.ndarray:
    """Volume × expression (in [0, 1]) of each note's channel at its onset tick (a change at the onset counts)."""
    level = np.ones(len(channel))
    for controller, default in CONTROL_DEFAULTS.items():
        value = np.full(len(channel), float(default))
        for ch in np.unique(channel):
            changes = sorted(controls.get((int(ch), controller), []))
            if not changes:
                continue
            ticks = np.array([t for t, _ in changes])
            values = np.array([default] + [v for _, v in changes], dtype=np.float64)
            mine = channel == ch
            value[mine] = values[np.searchsorted(ticks, start[mine], side="right")]
        level *= value / 127.0
    return level


def _sounding_stats(start: np.ndarray, end: np.ndarray, song_end: int) -> tuple[float, float]:
    """(fraction of sounding time with ≥ 2 notes, fraction of the song with ≥ 1 note), in ticks."""
    if len(start) == 0 or song_end <= 0:
        return 0.0, 0.0
    times = np.concatenate([start, end])
    steps = np.concatenate([np.ones(len(start)), -np.ones(len(end))])
    order = np.lexsort((steps, times))  # at equal times, ends (-1) before starts
    times, count = times[order], np.cumsum(steps[order])
    spans = np.diff(times).astype(np.float64)
    count = count[:-1]
    sounding = float(spans[count >= 1].sum())
    if sounding <= 0:
        return 0.0, 0.0
    return float(spans[count >= 2].sum()) / sounding, min(sounding / song_end, 1.0)
