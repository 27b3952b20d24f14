"""`midi-dancer animate`: the performance as an H-Anim LOA1 character — BVH file and/or preview."""

from __future__ import annotations

import argparse
from pathlib import Path

from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.character import animate, loa1_skeleton
from midi_dancer.planner.character.animation import frame_times
from midi_dancer.planner.character.bvh import UNITS, bvh_header, bvh_motion
from midi_dancer.planner.motion import MotionPlan
from midi_dancer.planner.music.song import MAX_SONG_SECONDS

from ..output_file import check_video, replacing
from .common import add_song_command, number
from .motion import midi_and_plan_from_args
from .paths import checked_output
from .progress import ProgressLine
from .sound import add_audio_options, check_audio_options, sound_under_video, write_audio

FRAMES_PER_PIECE = 8192  # frames animated at a time while a BVH is written


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "animate", run_animate, style=True, json=False)
    parser.add_argument("-o", "--output", metavar="OUT.bvh", help="write the BVH file")
    parser.add_argument("--fps", type=number(1, 240, "frames/s"), default=60.0, help="BVH frame rate (default 60)")
    parser.add_argument("--units", choices=tuple(UNITS), default="cm",
                        help="BVH lengths in centimetres (default, as the CMU files) or metres (Blender at scale 1)")
    parser.add_argument("--preview", metavar="OUT.gif|OUT.mp4", help="write a stick-figure preview")
    parser.add_argument("--seconds", type=number(0.1, MAX_SONG_SECONDS, "s"), metavar="S",
                        help="preview only the first S seconds")
    add_audio_options(parser)


def run_animate(args: argparse.Namespace) -> int:
    if not args.output and not args.preview and not args.audio:
        raise MidiDancerError("animate: give -o OUT.bvh, --preview OUT.gif and/or --audio OUT.wav")
    checked_output(args, args.output, (".bvh",))
    checked_output(args, args.preview, (".gif", ".mp4"))
    check_audio_options(args)
    check_video(args.preview)
    midi, source, plan = midi_and_plan_from_args(args)
    write_audio(args, midi)
    if args.output:
        write_bvh(plan, args.fps, Path(args.output), UNITS[args.units])
    if args.preview:
        from ..media.plots import preview_animation

        times = frame_times(plan, args.fps)
        if args.seconds is not None:
            times = times[times < args.seconds]
        with ProgressLine("drawing the preview") as progress:
            out = preview_animation(animate(plan, args.fps, times=times), plan.beat_times, args.preview,
                                    seconds=args.seconds, progress=progress.frames)
        print(f"wrote {out}")
        sound_under_video(args, str(out), midi)
    return 0


def write_bvh(plan: MotionPlan, fps: float, out: Path, mm_per_unit: float = UNITS["cm"]) -> None:
    """The plan's animation as a BVH file, animated and written FRAMES_PER_PIECE frames at a time (a long
    song's rotations are never all in memory: 0.4 kB a frame), all or nothing, with a progress line on a
    terminal."""
    times, unreachable = frame_times(plan, fps), 0
    with ProgressLine("writing the BVH") as progress, replacing(out) as temporary, temporary.open("w") as handle:
        handle.write(bvh_header(loa1_skeleton(), len(times), fps, mm_per_unit))
        for start in range(0, len(times), FRAMES_PER_PIECE):
            piece = animate(plan, fps, times=times[start : start + FRAMES_PER_PIECE])
            for chunk in bvh_motion(piece, mm_per_unit):
                handle.write(chunk)
            unreachable += sum(piece.out_of_reach.values())
            progress((start + FRAMES_PER_PIECE) / len(times))
    print(f"wrote {out}: {len(times)} frames at {fps:g} fps (wrist targets out of reach: {unreachable})")
