"""`midi-dancer plan` and `midi-dancer plot`: the motion planned for a song."""

from __future__ import annotations

import argparse
from typing import Any

import mido
import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.motion import MotionPlan, plan_song

from ..rig import Rig
from ..rig.retarget import style_for_rig
from .common import add_song_command, midi_from_args, number, song_from_args, style_from_args
from .output import format_table, print_json
from .paths import checked_output

SUMMARY_HZ = 100.0  # sampling rate of the plan summary's ranges and speeds


def register(sub: argparse._SubParsersAction) -> None:
    plan = add_song_command(sub, "plan", run_plan, style=True)
    plan.add_argument("--keys", action="store_true", help="list every right-hand key")
    plot = add_song_command(sub, "plot", run_plot, style=True, json=False)
    plot.add_argument("-o", "--output", required=True, metavar="FILE.png", help="picture to write")
    plot.add_argument("--from", dest="start", type=song_time, metavar="T",
                      help="start of the window: seconds (12.5) or a bar (9b: where bar 9 starts; bars from 1)")
    plot.add_argument("--to", dest="end", type=song_time, metavar="T",
                      help="end of the window: seconds, or a bar (16b: where bar 16 ends) (default: the song's end, "
                           "or for a longer song a page of about 30 s)")
    plot.add_argument("--segments", type=number(1, 10_000, integer=True), metavar="N",
                      help="only the first N segments (default: the whole song, or the window)")


def plan_from_args(args: argparse.Namespace, rig: Rig | None = None) -> tuple[str, MotionPlan]:
    """The song the command names and its plan with the style it names (fitted to `rig` when given:
    `style_for_rig`)."""
    song = song_from_args(args)  # (the MIDI file is let go first: on a long song mido holds ~0.2 kB an event)
    return song.source, _plan(song, args, rig)


def midi_and_plan_from_args(args: argparse.Namespace, rig: Rig | None = None) -> tuple[mido.MidiFile, str, MotionPlan]:
    """`plan_from_args`, with the MIDI file it was read from (for its sound)."""
    midi, song = midi_from_args(args)
    return midi, song.source, _plan(song, args, rig)


def _plan(song, args: argparse.Namespace, rig: Rig | None) -> MotionPlan:
    style = style_from_args(args)
    if rig is not None:
        style = style_for_rig(style, rig)
    return plan_song(song, style, args.melody_track, args.rhythm_track)


def plan_summary(plan: MotionPlan) -> dict[str, Any]:
    t = np.arange(0.0, plan.duration_s, 1.0 / SUMMARY_HZ)
    frames = plan.sample(t)
    speed = np.linalg.norm(np.diff(frames.right, axis=0), axis=1) * SUMMARY_HZ
    return {
        "duration_s": round(plan.duration_s, 3),
        "segments": len(plan.segmentation),
        "keys": len(plan.keys.times_s),
        "beat_keys": int(plan.keys.is_beat.sum()),
        "right_path_mm": round(float(plan.right.lengths.sum()), 1),
        "right_x_mm": [round(float(frames.right[:, 0].min()), 1), round(float(frames.right[:, 0].max()), 1)],
        "right_y_mm": [round(float(frames.right[:, 1].min()), 1), round(float(frames.right[:, 1].max()), 1)],
        "right_speed_mm_s": {"median": round(float(np.median(speed)), 1) if len(speed) else 0.0,
                             "max": round(float(speed.max()), 1) if len(speed) else 0.0},
        "y_scaled_segments": int(np.sum(plan.keys.y_factor < 1)),
        "waist_lean_deg": [round(float(frames.waist_lean.min()), 2), round(float(frames.waist_lean.max()), 2)],
        "waist_yaw_deg": [round(float(frames.waist_yaw.min()), 2), round(float(frames.waist_yaw.max()), 2)],
        "head_pitch_deg": [round(float(frames.head_pitch.min()), 2), round(float(frames.head_pitch.max()), 2)],
        "left_path_mm": round(float(plan.left.lengths.sum()), 1),
    }


def run_plan(args: argparse.Namespace) -> int:
    source, plan = plan_from_args(args)
    summary = plan_summary(plan)
    if args.json:
        print_json({"source": source, "style": args.style, "summary": summary, "keys": plan.events()})
        return 0
    print(f"{source}: style {args.style}")
    for key, value in summary.items():
        print(f"  {key:20s} {value}")
    if args.keys:
        rows = [(i, f"{e['t_s']:.3f}", f"{e['x_mm']:.1f}", f"{e['y_mm']:.1f}", "beat" if e["beat"] else "",
                 e["segment"]) for i, e in enumerate(plan.events())]
        print(format_table(("#", "t s", "x mm", "y mm", "", "segment"), rows))
    return 0


PICTURE_SUFFIXES = (".png", ".svg", ".pdf")


def run_plot(args: argparse.Namespace) -> int:
    from ..media.plots import plot_plan

    checked_output(args, args.output, PICTURE_SUFFIXES)
    if args.segments is not None and (args.start is not None or args.end is not None):
        raise MidiDancerError("plot: give --segments or a window (--from/--to), not both")
    song = song_from_args(args)
    plan = plan_song(song, style_from_args(args), args.melody_track, args.rhythm_track)
    start, end = plot_window(args, song.grid.bar_seconds, plan)
    out = plot_plan(plan, args.output, (start, end), title=f"{song.source} — style {args.style}",
                    song_beats_s=song.grid.seconds)
    segments = [n for n, s in enumerate(plan.segmentation, 1) if s.end_s > start and s.start_s < end]
    whole = start <= 0.0 and end >= plan.duration_s
    print(f"wrote {out}: {start:.1f}–{end:.1f} s of {plan.duration_s:.1f} s"
          f"{' (the whole song)' if whole else ''}, segments {segments[0]}–{segments[-1]} of "
          f"{len(plan.segmentation)}, with the melody's piano roll")
    if end < plan.duration_s and args.end is None and args.segments is None:
        bar = int(np.searchsorted(song.grid.bar_seconds, end - 1e-6, side="right")) + 1
        print(f"  (a longer song is drawn a page of about {READABLE_S:.0f} s at a time: the next with --from {bar}b, "
              f"the whole song with --to {plan.duration_s:.0f})")
    return 0


def song_time(text: str) -> tuple[str, float]:
    """A time in a song as the options give it: ("s", seconds) for `12.5` / `12.5s`, ("bar", N) for `9b`."""
    value = text.strip().lower()
    kind = "bar" if value.endswith("b") else "s"
    try:
        number_given = float(value.rstrip("bs"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a time: seconds (12.5) or a bar (9b)") from None
    if not np.isfinite(number_given) or number_given < (1 if kind == "bar" else 0):
        raise argparse.ArgumentTypeError(f"{text!r}: seconds from 0, bars from 1")
    if kind == "bar" and not number_given.is_integer():
        raise argparse.ArgumentTypeError(f"{text!r}: a bar is a whole number (9b)")
    return kind, number_given


READABLE_S = 30.0  # a plot of a longer song shows its first bars up to about this long (the rest: --from/--to)


def default_end(start: float, bar_ends: np.ndarray, duration_s: float) -> float:
    """The end of a plot with no --to: the song's end when it is short enough to read in one picture (up to
    1.5 × READABLE_S), else the end of the bar that is sounding READABLE_S after `start`."""
    if duration_s - start <= 1.5 * READABLE_S:
        return duration_s
    later = bar_ends[bar_ends >= start + READABLE_S]
    return float(later[0]) if len(later) else duration_s


def plot_window(args: argparse.Namespace, bar_seconds: np.ndarray, plan: MotionPlan) -> tuple[float, float]:
    """The (start, end) seconds the plot shows: --from/--to, or the first --segments, or the whole song."""
    if args.segments is not None:
        segments = list(plan.segmentation)[: args.segments]
        return 0.0, segments[-1].end_s
    bars = len(bar_seconds)
    ends = np.append(bar_seconds[1:], plan.duration_s)

    def at(given: tuple[str, float] | None, default: float, edge: np.ndarray) -> float:
        if given is None:
            return default
        kind, value = given
        if kind == "s":
            return min(value, plan.duration_s)
        if value > bars:
            raise MidiDancerError(f"plot: bar {value:g} is past the song's end (it has {bars} bars)")
        return float(edge[int(value) - 1])

    start = at(args.start, 0.0, bar_seconds)
    end = at(args.end, default_end(start, ends, plan.duration_s), ends)
    if end <= start:
        raise MidiDancerError(f"plot: the window {start:.1f}–{end:.1f} s is empty (--to must come after --from)")
    return start, end

