"""`midi-dancer rig export`: the rig as a physical model, MJCF (MuJoCo's viewer) or URDF (RViz, MoveIt)."""

from __future__ import annotations

import argparse

from ..output_file import replacing
from ..rig import load_rig
from .paths import checked_output
from .retarget import add_rig_option

FORMATS = {"mjcf": (".xml", ".mjcf"), "urdf": (".urdf",)}


def register(sub: argparse._SubParsersAction) -> None:
    rig = sub.add_parser("rig", help="the rig as a physical model (rig export --mjcf|--urdf)")
    verbs = rig.add_subparsers(dest="verb", metavar="VERB", required=True)
    export = verbs.add_parser("export", help="write the rig's links, joints and masses as MJCF or URDF")
    add_rig_option(export)
    kind = export.add_mutually_exclusive_group(required=True)
    kind.add_argument("--mjcf", action="store_const", const="mjcf", dest="format", help="MuJoCo's MJCF (.xml)")
    kind.add_argument("--urdf", action="store_const", const="urdf", dest="format", help="URDF (.urdf)")
    export.add_argument("-o", "--output", required=True, metavar="FILE", help="where to write it")
    export.set_defaults(handler=run_export)


def run_export(args: argparse.Namespace) -> int:
    from ..rig_model import rig_mjcf, rig_urdf

    checked_output(args, args.output, FORMATS[args.format])
    rig = load_rig(args.rig)
    text = rig_mjcf(rig) if args.format == "mjcf" else rig_urdf(rig)
    with replacing(args.output) as temporary:
        temporary.write_text(text + "\n")
    joints = ", ".join(j.name for j in rig.joints)
    print(f"wrote {args.output}: {rig.name} as {args.format.upper()} ({len(rig.joints)} joints: {joints})")
    return 0
