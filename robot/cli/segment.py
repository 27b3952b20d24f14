"""`midi-dancer segment`: cut the melody into segments (one sweep of the hand each)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.music import Melody
from midi_dancer.planner.music.pitch import note_name
from midi_dancer.planner.segment import METHODS, Objective, Segmentation, SegmentLimits, segment_melody
from midi_dancer.planner.segment.paper import PAPER_MAX_ENTRIES
from midi_dancer.planner.style import Style, StyleError

from .common import add_song_command, melody_from_args
from .output import format_table, print_json
from .progress import ProgressLine


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "segment", run_segment)
    parser.add_argument("--method", choices=METHODS, default="optimal",
                        help="optimal: exact least mean score (default); paper: the paper's interval DP")
    parser.add_argument("--weights", default="1,1,1,1", metavar="W1,W2,W3,W4",
                        help="weights of f1 (end on beat/rest), f2 (octave range), f3 (beat density), "
                             "f4 (length v) (default 1,1,1,1)")
    parser.add_argument("--v", type=float, default=2.0, metavar="BEATS",
                        help="preferred segment length in beats (default 2)")
    parser.add_argument("--max-notes", type=int, default=SegmentLimits.max_notes, metavar="N",
                        help="longest segment in entries, 0 for no limit (default %(default)s)")
    parser.add_argument("--max-beats", type=float, default=SegmentLimits.max_beats, metavar="BEATS",
                        help="longest segment in beats, 0 for no limit (default %(default)s); "
                             "--max-notes 0 --max-beats 0 --method paper is the paper as written")


def parse_weights(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise MidiDancerError(f"--weights: expected four numbers like 1,1,1,1, got {text!r}")
    return values  # type: ignore[return-value]


def objective_from_args(args: argparse.Namespace) -> tuple[Objective, SegmentLimits]:
    """The objective and limits the options name, within the style's ranges (docs/motion.md)."""
    try:
        style = Style(weights=parse_weights(args.weights), v=args.v, max_segment_notes=args.max_notes,
                      max_segment_beats=args.max_beats)
    except StyleError as exc:
        raise MidiDancerError(f"segment options: {exc}") from None
    limits = SegmentLimits(max_notes=style.max_segment_notes or None, max_beats=style.max_segment_beats or None)
    return Objective(style.weights, style.v), limits


def segmentation_rows(melody: Melody, segmentation: Segmentation) -> list[dict[str, Any]]:
    rows = []
    for s in segmentation:
        notes = melody.pitch[s.first : s.stop][~melody.is_rest[s.first : s.stop]]
        last = s.stop - 1
        rows.append({
            "first": s.first,
            "stop": s.stop,
            "entries": s.size,
            "start_s": round(s.start_s, 4),
            "end_s": round(s.end_s, 4),
            "start_beat": round(s.start_beat, 4),
            "end_beat": round(s.end_beat, 4),
            "pitch_min": int(notes.min()) if len(notes) else None,
            "pitch_max": int(notes.max()) if len(notes) else None,
            "ends_on": "rest" if melody.is_rest[last] else "beat" if melody.is_beat[last] else "note",
            "score": round(s.score, 6),
        })
    return rows


def run_segment(args: argparse.Namespace) -> int:
    objective, limits = objective_from_args(args)
    song, melody = melody_from_args(args)
    track = melody.track
    if args.method == "paper" and len(melody) > PAPER_MAX_ENTRIES:
        raise MidiDancerError(
            f"{song.source}: the paper method's table for {len(melody)} entries is too large "
            f"(limit {PAPER_MAX_ENTRIES}); use --method optimal")
    with ProgressLine(f"segmenting ({args.method})") as progress:
        segmentation = segment_melody(melody, objective, args.method, limits, progress)
    rows = segmentation_rows(melody, segmentation)
    if args.json:
        print_json({"source": song.source, "melody_track": track.index, "method": segmentation.method,
                    "weights": list(objective.weights), "v_beats": objective.v_beats,
                    "entries": len(melody), "segments": len(rows),
                    "mean_score": round(segmentation.mean_score, 9), "passes": segmentation.passes,
                    "segmentation": rows})
        return 0
    print(f"{song.source}: melody {track.label()}, {len(melody)} entries, method {segmentation.method}")
    print(format_segment_table(rows))
    sizes = np.array([r["entries"] for r in rows])
    print(f"{len(rows)} segments, mean score {segmentation.mean_score:.4f}, "
          f"entries per segment {sizes.min()}–{sizes.max()} (median {np.median(sizes):g})")
    return 0


def format_segment_table(rows: list[dict[str, Any]]) -> str:
    table = [
        (
            i,
            f"{r['first']}–{r['stop'] - 1}",
            f"{r['start_s']:.2f}",
            f"{r['end_s']:.2f}",
            f"{r['end_beat'] - r['start_beat']:.2f}",
            "" if r["pitch_min"] is None else f"{note_name(r['pitch_min'])}–{note_name(r['pitch_max'])}",
            r["ends_on"],
            f"{r['score']:.3f}",
        )
        for i, r in enumerate(rows)
    ]
    return format_table(("#", "entries", "start s", "end s", "beats", "range", "ends on", "score"), table)
