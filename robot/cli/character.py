"""`midi-dancer animate`: the performance as an H-Anim LOA1 character — BVH file and/or preview."""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.character import animate, bvh_chunks
from planner.character.bvh import FRAMES_PER_CHUNK
from planner.errors import MidiDancerError
from planner.music.song import MAX_SONG_SECONDS
from robot.cli.common import add_song_command, number
from robot.cli.motion import plan_from_args
from robot.cli.paths import checked_output
from robot.cli.progress import ProgressLine
from robot.output_file import replacing


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "animate", "the performance as a character: BVH (Blender, MotionBuilder…) "
                              "and a preview", run_animate, style=True, json=False)
    parser.add_argument("-o", "--output", metavar="OUT.bvh", help="write the BVH file")
    parser.add_argument("--fps", type=number(1, 240, "frames/s"), default=60.0, help="BVH frame rate (default 60)")
    parser.add_argument("--preview", metavar="OUT.gif|OUT.mp4", help="write a stick-figure preview")
    parser.add_argument("--seconds", type=number(0.1, MAX_SONG_SECONDS, "s"), metavar="S",
                        help="preview only the first S seconds")


def run_animate(args: argparse.Namespace) -> int:
    if not args.output and not args.preview:
        raise MidiDancerError("animate: give -o OUT.bvh and/or --preview OUT.gif")
    checked_output(args, args.output, (".bvh",))
    checked_output(args, args.preview, (".gif", ".mp4"))
    source, plan = plan_from_args(args)
    animation = animate(plan, fps=args.fps)
    if args.output:
        out = Path(args.output)
        with ProgressLine("writing the BVH") as progress, replacing(out) as temporary, temporary.open("w") as handle:
            for k, chunk in enumerate(bvh_chunks(animation)):  # the hierarchy, then FRAMES_PER_CHUNK frames each
                handle.write(chunk)
                progress(k * FRAMES_PER_CHUNK / max(animation.frames, 1))
        print(f"wrote {out}: {animation.frames} frames at {args.fps:g} fps "
              f"(wrist targets out of reach: {sum(animation.out_of_reach.values())})")
    if args.preview:
        from robot.plots import preview_animation

        out = preview_animation(animation, plan.beat_times, args.preview, seconds=args.seconds)
        print(f"wrote {out}")
    return 0
