"""`midi-dancer retarget`: the plan of a song as a rig's joint trajectory, with a feasibility report."""

from __future__ import annotations

import argparse

from midi_dancer.planner.music.song import MAX_SONG_SECONDS

from ..rig import load_rig
from ..rig.retarget import RetargetReport, retarget
from ..rig.verdict import feasibility_verdict
from .common import add_rig_option, add_song_command, number
from .motion import midi_and_plan_from_args, plan_from_args
from .output import format_table, print_json
from .paths import checked_output
from .progress import ProgressLine
from .sound import sound_under_video


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "retarget", run_retarget, style=True)
    add_rig_option(parser)
    parser.add_argument("-o", "--output", metavar="OUT.csv|OUT.npz", help="write the trajectory")
    parser.add_argument("--report", action="store_true", help="print the feasibility report per joint")
    parser.add_argument("--plot", metavar="OUT.png", help="draw the rig's wrist against the plan and every joint "
                                                          "against its limits (the first --seconds)")
    parser.add_argument("--preview", metavar="OUT.gif|OUT.mp4",
                        help="the robot itself (the rig's links) performing it (rendered by MuJoCo)")
    parser.add_argument("--seconds", type=number(0.1, MAX_SONG_SECONDS, "s"), metavar="S",
                        help="--plot: the first S seconds (default 8); --preview: only the first S seconds")
    parser.add_argument("--soundfont", metavar="FILE.sf2", help="the SoundFont for a --preview OUT.mp4's sound")


HEAVY_TORQUE = 0.5  # a joint asking more than this share of its stall torque gets a warning


def format_report(report: RetargetReport) -> str:
    rows = [(j.name, j.limited_samples, f"{j.largest_change_deg:.2f}", f"{j.demanded_speed_ratio:.2f}",
             f"{j.speed_ratio:.2f}", f"{j.acceleration_ratio:.2f}",
             "–" if j.torque_ratio is None else f"{j.torque_ratio:.2f}") for j in report.joints]
    table = format_table(("joint", "limited", "max change °", "plan speed/limit", "speed/limit", "accel/limit",
                          "torque/stall"), rows)
    scales = ", ".join(f"{side} ×{k:.3f}" for side, k in report.workspace_scale.items())
    unreachable = sum(report.unreachable_samples.values())
    heavy = [j for j in report.joints if j.torque_ratio is not None and j.torque_ratio > HEAVY_TORQUE]
    warning = "".join(f"\nwarning: {j.name} asks {j.torque_ratio:.0%} of its servo's stall torque at its peak "
                      f"(ROBOTIS: about a fifth for steady motion): it will lag and sag; lighten or slow it"
                      for j in heavy)
    return (f"{table}\nworkspace scale: {scales}; unreachable wrist targets: {unreachable}; "
            f"feasibility iterations: {report.iterations}{warning}")


def run_retarget(args: argparse.Namespace) -> int:
    checked_output(args, args.output, (".csv", ".npz"))
    checked_output(args, args.plot, (".png",))
    checked_output(args, args.preview, (".gif", ".mp4"))
    rig = load_rig(args.rig)
    if args.preview:
        from ..media.render import check_render

        check_render(args.preview)  # before the planning and the retarget
    if args.preview:  # its sound needs the MIDI file; else it is let go before the planning (a long song's is large)
        midi, source, plan = midi_and_plan_from_args(args, rig)
    else:
        midi, (source, plan) = None, plan_from_args(args, rig)
    with ProgressLine("retargeting") as progress:
        trajectory, report = retarget(plan, rig, progress)
    written = trajectory.save(args.output) if args.output else None
    verdict = feasibility_verdict(report, args.style)
    if args.json:
        print_json({"source": source, "rig": rig.source, "output": str(written) if written else None,
                    "report": report.as_dict(), "verdict": verdict.as_dict()})
        return 0
    print(f"{source} → {rig.name}: {report.samples} samples at {report.rate_hz:g} Hz, "
          f"{len(trajectory.names)} joints; limited samples {report.limited_samples}, largest change "
          f"{report.largest_change_deg:.2f}°, worst speed {report.worst_speed_ratio:.2f} of the limit")
    print(verdict.line())
    if args.report:
        print(format_report(report))
    if written:
        print(f"wrote {written}")
    if args.plot:
        from ..media.plots import plot_retarget

        seconds = args.seconds or 8.0
        out = plot_retarget(plan, rig, trajectory, args.plot, seconds=seconds)
        print(f"wrote {out}: the right wrist and every joint against its limits, first {seconds:g} s")
    if args.preview:
        from ..media.render import render_motion

        shown = trajectory.times_s <= (args.seconds or trajectory.times_s[-1])
        times = trajectory.times_s[shown]
        with ProgressLine("rendering") as progress:
            frames = render_motion(rig, times, trajectory.angles_rad[shown], args.preview, progress=progress)
        print(f"wrote {args.preview}: {rig.name}'s links, {frames} frames, {times[-1]:.1f} s")
        sound_under_video(args, args.preview, midi)
    return 0
