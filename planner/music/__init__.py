"""MIDI file → Song (tempo map, beat grid, tracks) → Melody (notes, rests, beats).

Typical use::

    song = load_song("song.mid")
    melody = melody_of(song)                      # automatic track choice
    melody = melody_of(song, melody="Flute", rhythm="grid")
"""

from __future__ import annotations

import dataclasses

from ..errors import SongError
from .lead import SWITCH_BARS, LeadSpan, lead_line, lead_notes
from .melody import (
    Melody,
    MelodyOptions,
    RhythmSource,
    extract_melody,
    melody_from_notes,
    rhythm_from_grid,
    rhythm_from_track,
)
from .roles import TrackRoles, choose_melody_track, choose_rhythm_track, gm_family, score_tracks
from .song import NoteArray, Song, Track, load_song, song_from_midi

GRID = "grid"  # rhythm choice meaning "take the beats from the beat grid"

__all__ = [
    "GRID", "LeadSpan", "Melody", "MelodyOptions", "NoteArray", "RhythmSource", "Song", "SongError", "Track",
    "TrackRoles", "extract_melody", "gm_family", "lead_melody", "load_song", "melody_of", "pick_tracks",
    "score_tracks", "song_from_midi",
]


def pick_tracks(
    song: Song, melody: int | str | None = None, rhythm: int | str | None = None
) -> tuple[Track, RhythmSource, list[TrackRoles]]:
    """The melody track and the rhythm source: as named, or chosen automatically when None.

    `rhythm` may be a track (index or name), `GRID` for the beat grid, or None: the best drum track, or the
    beat grid when the song has none. Also returns every track's role scores.
    """
    roles = score_tracks(song)
    melody_track = song.track(melody) if melody is not None else choose_melody_track(roles)
    if melody_track.note_count == 0:
        raise SongError(song.source, f"melody {melody_track.label()} has no notes")
    if isinstance(rhythm, str) and rhythm.strip().lower() == GRID:
        return melody_track, rhythm_from_grid(song), roles
    if rhythm is not None:
        rhythm_track = song.track(rhythm)
        if rhythm_track.note_count == 0:
            raise SongError(song.source, f"rhythm {rhythm_track.label()} has no notes")
    else:
        rhythm_track = choose_rhythm_track(roles, melody_track)
    source = rhythm_from_track(rhythm_track) if rhythm_track is not None else rhythm_from_grid(song)
    return melody_track, source, roles


def melody_of(
    song: Song,
    melody: int | str | None = None,
    rhythm: int | str | None = None,
    options: MelodyOptions | None = None,
    switch_bars: int = SWITCH_BARS,
) -> Melody:
    """The melody configuration of a song: the lead line (`music.lead`: the tune passes between the
    candidate tracks bar by bar, each new lead playing at least `switch_bars` bars in a row), or the one
    track named; with `switch_bars` 0, one track throughout (the paper: the automatic choice, or as named)."""
    track, source, roles = pick_tracks(song, melody, rhythm)
    if switch_bars <= 0:
        return extract_melody(song, track, source, options)
    spans = lead_line(song, roles, track if melody is not None else None, switch_bars)
    return lead_melody(song, spans, source, options) if any(s.track for s in spans) else extract_melody(
        song, track, source, options)


def lead_melody(song: Song, spans: tuple[LeadSpan, ...], rhythm: RhythmSource,
                options: MelodyOptions | None = None) -> Melody:
    """The melody configuration of a lead line (at least one span with a track); `Melody.track` is the
    track that leads the most bars."""
    notes = lead_notes(spans)
    bars: dict[int, int] = {}
    for span in spans:
        if span.track is not None:
            bars[span.track.index] = bars.get(span.track.index, 0) + span.stop_bar - span.start_bar
    main = song.tracks[max(bars, key=bars.__getitem__)]
    found = melody_from_notes(notes["pitch"], notes["velocity"], notes["start_beat"], notes["end_beat"],
                              song.seconds_at_beats, rhythm, options, main, notes["track"])
    return dataclasses.replace(found, lead=spans)
