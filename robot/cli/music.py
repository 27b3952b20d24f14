"""Commands that show the music model: `tracks`, `melody`, `demo-song`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from midi_dancer.planner.music import LeadSpan, Melody, Song, TrackRoles, gm_family, pick_tracks
from midi_dancer.planner.music.lead import lead_line
from midi_dancer.planner.music.pitch import note_name

from ..output_file import replacing
from .commands import summary
from .common import add_song_command, melody_from_args, song_from_args
from .output import format_table, print_json
from .paths import checked_output


def register(sub: argparse._SubParsersAction) -> None:
    add_song_command(sub, "tracks", run_tracks)
    add_song_command(sub, "melody", run_melody)

    demo_song = sub.add_parser("demo-song", help=summary("demo-song"))
    demo_song.add_argument("-o", "--output", required=True, metavar="OUT.mid", help="file to write")
    demo_song.set_defaults(handler=run_demo_song)


def song_summary(song: Song) -> dict[str, Any]:
    return {
        "source": song.source,
        "midi_type": song.midi_type,
        "ticks_per_quarter": song.ticks_per_quarter,
        "duration_s": round(song.duration_s, 3),
        "duration_beats": round(song.duration_beats, 3),
        "beats": len(song.grid.seconds),
        "bars": len(song.grid.bar_seconds),
        "tempo_changes": len(song.tempo.bpm()),
        "bpm_first": round(float(song.tempo.bpm()[0]), 3),
        "time_signatures": [f"{ts.numerator}/{ts.denominator}" for ts in song.time_signatures],
    }


def track_rows(roles: list[TrackRoles], melody_index: int, rhythm_index: int | None,
               lead: tuple[LeadSpan, ...] = ()) -> list[dict[str, Any]]:
    rows = []
    for r in roles:
        t = r.track
        rows.append(
            {
                "index": t.index,
                "name": t.name,
                "chosen": "melody" if t.index == melody_index else "rhythm" if t.index == rhythm_index else "",
                "lead_bars": sum(s.stop_bar - s.start_bar for s in lead if s.track is t),
                "role": r.guess,
                "scores": r.scores,
                "notes": t.note_count,
                "pitch_min": t.pitch_min,
                "pitch_max": t.pitch_max,
                "pitch_mean": round(t.pitch_mean, 2) if t.pitch_mean is not None else None,
                "channels": [c + 1 for c in t.channels],  # as musicians count them: 1–16
                "program": t.program,
                "family": "drums" if t.is_drum else gm_family(t.program),
                "polyphony": round(t.polyphony, 3),
                "is_drum": t.is_drum,
            }
        )
    return rows


def format_track_table(rows: list[dict[str, Any]]) -> str:
    headers = ("#", "name", "chosen", "role", "score", "melody", "leads", "notes", "range", "ch", "family", "poly")
    table = [
        (
            r["index"],
            r["name"][:24],
            r["chosen"],
            r["role"],
            f"{r['scores'][r['role']]:.2f}",
            f"{r['scores']['melody']:.2f}",
            f"{r['lead_bars']} bars" if r["lead_bars"] else "",
            r["notes"],
            "" if r["is_drum"] else f"{note_name(r['pitch_min'])}–{note_name(r['pitch_max'])}",
            ",".join(str(c) for c in r["channels"]),
            r["family"],
            f"{r['polyphony']:.2f}",
        )
        for r in rows
    ]
    return format_table(headers, table)


def format_lead_line(spans: tuple[LeadSpan, ...]) -> str:
    """The lead line in one line: which track leads which bars (counted from 1, as musicians do)."""
    parts = [f"bars {s.start_bar + 1}–{s.stop_bar}: {s.track.label() if s.track else 'no lead'}"
             for s in spans if s.stop_bar > s.start_bar]
    return "; ".join(parts)


def run_tracks(args: argparse.Namespace) -> int:
    song = song_from_args(args)
    melody_track, rhythm, roles = pick_tracks(song, args.melody_track, args.rhythm_track)
    lead = lead_line(song, roles, melody_track if args.melody_track is not None else None)
    rhythm_index = rhythm.track.index if rhythm.track is not None else None
    rows = track_rows(roles, melody_track.index, rhythm_index, lead)
    if args.json:
        print_json({"song": song_summary(song), "melody_track": melody_track.index,
                    "rhythm": {"kind": rhythm.kind, "track": rhythm_index, "detail": rhythm.detail},
                    "lead": [s.record() for s in lead], "tracks": rows})
        return 0
    s = song_summary(song)
    print(f"{song.source}: type {s['midi_type']}, {s['duration_s']:.1f} s, {s['bars']} bars, "
          f"{s['bpm_first']:g} BPM at the start, {s['tempo_changes']} tempo segment(s), "
          f"meter {', '.join(s['time_signatures']) or '4/4 (default)'}")
    print(format_track_table(rows))
    print(f"melody: {melody_track.label()}; beats from: {rhythm.describe()}")
    print(f"lead line: {format_lead_line(lead)}")
    return 0


def melody_summary(melody: Melody) -> dict[str, Any]:
    notes = ~melody.is_rest
    return {
        "melody_track": melody.track.index,
        "rhythm": melody.rhythm.describe(),
        "entries": len(melody),
        "notes": melody.note_count,
        "rests": int(melody.is_rest.sum()),
        "beats": melody.beat_count,
        "staccato": int(melody.staccato.sum()),
        "pitch_min": int(melody.pitch[notes].min()),
        "pitch_max": int(melody.pitch[notes].max()),
        "lead": [s.record() for s in melody.lead],
    }


def format_melody_table(melody: Melody) -> str:
    rows = []
    for i, rec in enumerate(melody.records()):
        rows.append(
            (
                i,
                "rest" if rec["kind"] == "rest" else note_name(rec["pitch"]),
                f"{rec['onset_s']:.3f}",
                f"{rec['onset_beat']:.3f}",
                f"{rec['rhythm_beats']:.3f}",
                f"{rec['intensity']:.0f}",
                "beat" if rec["is_beat"] else "",
                "stacc." if rec["staccato"] else "",
                rec.get("track", ""),
            )
        )
    return format_table(("#", "pitch", "onset s", "onset beat", "rhythm", "intens.", "isBeat", "", "track"), rows)


def run_melody(args: argparse.Namespace) -> int:
    song, melody = melody_from_args(args)
    if args.json:
        print_json({"song": song_summary(song), "summary": melody_summary(melody), "melody": melody.records()})
        return 0
    s = melody_summary(melody)
    print(f"{song.source}: melody {melody.track.label() if melody.track else '-'}, beats from {s['rhythm']}")
    print(format_melody_table(melody))
    print(f"{s['notes']} notes, {s['rests']} rests, {s['beats']} on a beat, {s['staccato']} staccato, "
          f"range {note_name(s['pitch_min'])}–{note_name(s['pitch_max'])}")
    if melody.lead:
        print(f"lead line: {format_lead_line(melody.lead)}")
    return 0


def run_demo_song(args: argparse.Namespace) -> int:
    from midi_dancer.planner.music.demo import demo_midi

    out = Path(checked_output(args, args.output, (".mid", ".midi")))
    with replacing(out) as temporary:
        demo_midi().save(temporary)
    print(f"wrote {out}")
    return 0
