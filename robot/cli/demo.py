"""`midi-dancer demo`: the main job end to end on built-in defaults (bundled song, default settings).

It grows as the product grows; today it shows the music model of the bundled song, its segments, the
motion plan (with a picture), the dance itself (a short video of the character, with the song's sound),
a dry run on the simulated bus (with a picture of its report), and a short live-mode rehearsal.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.motion import plan_song
from midi_dancer.planner.music import melody_of, pick_tracks, song_from_midi
from midi_dancer.planner.music.demo import TITLE, demo_midi
from midi_dancer.planner.style import Style

from .commands import command_parser, summary
from .common import DEMO_SOURCE
from .motion import plan_summary
from .music import format_melody_table, format_track_table, melody_summary, track_rows
from .segment import format_segment_table, segmentation_rows

DEFAULT_OUTPUT = Path("demo-output")


def register(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help=summary("demo"))
    demo.add_argument("--output-dir", type=Path, default=DEFAULT_OUTPUT, metavar="DIR",
                      help=f"where the demo writes its pictures (default: {DEFAULT_OUTPUT}/)")
    demo.set_defaults(handler=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    song = song_from_midi(demo_midi(), DEMO_SOURCE)
    track, rhythm, roles = pick_tracks(song)
    melody = melody_of(song)
    print(f"== {TITLE}: {song.duration_s:.0f} s, {len(song.grid.bar_seconds)} bars ==")
    print()
    print("Tracks (automatic choice):")
    rhythm_index = rhythm.track.index if rhythm.track is not None else None
    print(format_track_table(track_rows(roles, track.index, rhythm_index)))
    print()
    print(f"Melody of {track.label()}, beats from {rhythm.describe()}:")
    print(format_melody_table(melody))
    s = melody_summary(melody)
    print(f"{s['notes']} notes, {s['rests']} rests, {s['beats']} on a beat")
    print()
    plan = plan_song(song, Style())
    segmentation = plan.segmentation
    print(f"Segments (one sweep of the hand each; exact optimum, mean score {segmentation.mean_score:.4f}):")
    print(format_segment_table(segmentation_rows(plan.melody, segmentation)))
    print()
    print("Motion plan (style default):")
    for key, value in plan_summary(plan).items():
        print(f"  {key:20s} {value}")
    try:
        args.output_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MidiDancerError(f"{args.output_dir}: cannot create ({exc.strerror or exc})") from exc
    from ..media.plots import PlottingUnavailable, plot_plan

    try:
        picture = plot_plan(plan, args.output_dir / "plan.png", title=f"{TITLE} — style default")
        print(f"Wrist paths and channels: {picture}")
    except PlottingUnavailable as missing:  # `pip install .` without the viz extra: the rest still runs
        print(f"Wrist paths and channels: skipped ({missing})")
    _dance_video(args.output_dir)
    print()
    print("Dry run on the simulated bus (rig upper-body-8, no hardware):", flush=True)
    report = args.output_dir / "perform-report.json"
    perform_args = _command_line(["perform", "--sim", "--quiet", "--report", str(report)])
    status = perform_args.handler(perform_args)
    print(f"Full report: {report}")
    if status:
        return status
    _report_picture(report, args.output_dir / "perform-report.png")
    print()
    print("Live mode, rehearsed: the song played into the live engine as a keyboard would (react mode, 10 s):",
          flush=True)
    live_report = args.output_dir / "live-report.json"
    live_args = _command_line(["live", "--sim", "--from-file", "--duration", "10", "--quiet",
                               "--report", str(live_report)])
    status = live_args.handler(live_args)
    print(f"Full report: {live_report}")
    return status


DANCE_SECONDS = 8.0  # the demo's video of the dance: its first seconds


def _dance_video(folder: Path) -> None:
    """The dance itself: the character performing the song's first DANCE_SECONDS, as `animate --preview`
    draws it — an MP4 with the song's sound where ffmpeg is, else a GIF; skipped without matplotlib."""
    import shutil

    from ..media.plots import PlottingUnavailable, require_plotting

    try:
        require_plotting()
    except PlottingUnavailable as missing:
        print(f"The dance, drawn: skipped ({missing})")
        return
    video = folder / ("dance.mp4" if shutil.which("ffmpeg") else "dance.gif")
    print(f"The dance, drawn (the character, the first {DANCE_SECONDS:g} s"
          + (", with the song's sound):" if video.suffix == ".mp4" else "; MP4 with sound needs ffmpeg):"), flush=True)
    animate_args = _command_line(["animate", "--preview", str(video), "--seconds", str(DANCE_SECONDS)])
    animate_args.handler(animate_args)
    print(f"Watch it: {video}")


def _report_picture(report: Path, out: Path) -> None:
    """The dry run's report as a picture (planned vs true motion of each joint), when matplotlib is there."""
    from ..media.plots import PlottingUnavailable, plot_report
    from .report import read_report

    try:
        plot_report(read_report(report), out)
        print(f"Planned vs true motion of each joint: {out}")
    except PlottingUnavailable as missing:
        print(f"Planned vs true motion of each joint: skipped ({missing})")


def _command_line(argv: list[str]) -> argparse.Namespace:
    """`midi-dancer perform …` / `midi-dancer live …` parsed as the command line would (the demo runs
    them as a user would)."""
    from . import character, live, perform

    return command_parser((perform, live, character)).parse_args(argv)
