"""`midi-dancer rig export`: the rig as a physical model, MJCF (MuJoCo's viewer) or URDF (RViz, MoveIt);
`midi-dancer rig render`: a picture of the robot itself (its links) moving, from a trajectory or a record."""

from __future__ import annotations

import argparse

from midi_dancer.errors import MidiDancerError

from ..output_file import replacing
from ..rig import load_rig
from .commands import summary
from .common import add_rig_option
from .paths import checked_output

FORMATS = {"mjcf": (".xml", ".mjcf"), "urdf": (".urdf",)}


def register(sub: argparse._SubParsersAction) -> None:
    rig = sub.add_parser("rig", help=summary("rig"))
    verbs = rig.add_subparsers(dest="verb", metavar="VERB", required=True)
    export = verbs.add_parser("export", help="write the rig's links, joints and masses as MJCF or URDF")
    add_rig_option(export)
    kind = export.add_mutually_exclusive_group(required=True)
    kind.add_argument("--mjcf", action="store_const", const="mjcf", dest="format", help="MuJoCo's MJCF (.xml)")
    kind.add_argument("--urdf", action="store_const", const="urdf", dest="format", help="URDF (.urdf)")
    export.add_argument("-o", "--output", required=True, metavar="FILE", help="where to write it")
    export.set_defaults(handler=run_export)
    render = verbs.add_parser("render", help="the robot itself moving (GIF or MP4), from a retargeted trajectory "
                                             "or a simulator's record")
    add_rig_option(render)
    source = render.add_mutually_exclusive_group(required=True)
    source.add_argument("--trajectory", metavar="FILE", help="a joint trajectory (`retarget -o FILE.csv|npz`)")
    source.add_argument("--record", metavar="FILE.npz", help="a simulator's 1 kHz truth (`perform --sim --record`)")
    render.add_argument("-o", "--output", required=True, metavar="FILE", help="the picture: .gif or .mp4")
    render.set_defaults(handler=run_render, reads_record=True)


def run_export(args: argparse.Namespace) -> int:
    from ..rig.rig_model import rig_mjcf, rig_urdf

    checked_output(args, args.output, FORMATS[args.format])
    rig = load_rig(args.rig)
    text = rig_mjcf(rig) if args.format == "mjcf" else rig_urdf(rig)
    with replacing(args.output) as temporary:
        temporary.write_text(text + "\n")
    joints = ", ".join(j.name for j in rig.joints)
    print(f"wrote {args.output}: {rig.name} as {args.format.upper()} ({len(rig.joints)} joints: {joints})")
    return 0


def run_render(args: argparse.Namespace) -> int:
    import numpy as np

    from ..media.render import check_render, render_motion
    from ..perform.analysis import true_angles
    from ..rig.trajectory import load_trajectory
    from ..sim import load_recording
    from .progress import ProgressLine

    checked_output(args, args.output, (".gif", ".mp4"))
    check_render(args.output)
    rig = load_rig(args.rig)
    if args.trajectory:
        trajectory = load_trajectory(args.trajectory)
        missing = [j.name for j in rig.joints if j.name not in trajectory.names]
        if missing:
            raise MidiDancerError(f"{args.trajectory}: no column for {', '.join(missing)} of {rig.name} "
                                  "(retarget it for this rig)")
        times = trajectory.times_s
        angles = np.stack([trajectory.column(j.name) for j in rig.joints], axis=1)
    else:
        try:
            recording = load_recording(args.record)
            ids = [int(i) for i in recording["ids"]]
            recording["t_s"], recording["position_ticks"]  # noqa: B018 - both must be there
        except (OSError, ValueError, KeyError, EOFError) as exc:
            why = f"{exc}: " if isinstance(exc, ValueError) and str(exc).startswith("is ") else ""
            raise MidiDancerError(f"{args.record}: {why or 'not '}a simulator record is an .npz that "
                                  "`perform --sim --record` or `sim --record` writes") from None
        missing = [j.name for j in rig.joints if j.servo_id not in ids]
        if missing:
            raise MidiDancerError(f"{args.record}: no servo of {', '.join(missing)} in the record ({rig.name}'s IDs)")
        times, angles, _ = true_angles(rig, recording, 0.0)
    with ProgressLine("rendering") as progress:
        frames = render_motion(rig, times, angles, args.output, progress=progress)
    print(f"wrote {args.output}: {rig.name}'s links, {frames} frames, {times[-1] - times[0]:.1f} s")
    return 0
