"""`midi-dancer report`: a performance's JSON report (`perform --report R.json`) as a picture."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import printable, read_bounded

from .commands import summary
from .motion import PICTURE_SUFFIXES
from .paths import checked_output

MAX_REPORT_BYTES = 64 << 20  # a 6-hour show of 8 joints writes ~30 MB; json then holds ~10× that in memory


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("report", help=summary("report"))
    parser.add_argument("report_file", metavar="R.json", help="the report perform wrote")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.png", help="picture to write (.png, .svg, .pdf)")
    parser.add_argument("--rig", metavar="NAME", help="a report of several rigs: the one to draw (default: the first)")
    parser.set_defaults(handler=run_report)


def run_report(args: argparse.Namespace) -> int:
    from ..media.plots import plot_report

    checked_output(args, args.output, PICTURE_SUFFIXES)
    result = read_report(Path(args.report_file), args.rig)
    out = plot_report(result, args.output)
    print(f"wrote {out}: {len(result['motion']['joints'])} joints over {len(result['motion']['t_s'])} "
          f"telemetry reads, {len(result['motion']['beats_s'])} beats, {result.get('comm_errors', 0)} comm errors")
    feasibility = result.get("retarget")
    verdict = feasibility.get("verdict") if isinstance(feasibility, dict) else None
    if isinstance(verdict, dict) and isinstance(verdict.get("line"), str):
        print(printable(verdict["line"])[:400])
    return 0


def read_report(path: Path, rig: str | None = None) -> dict:
    """A perform report with its motion record (of several rigs': the one named `rig`, else the first);
    one line naming the file for anything else."""
    if not path.exists() and not path.is_symlink():
        raise MidiDancerError(f"{path}: no such report")
    data = read_bounded(path, MidiDancerError, MAX_REPORT_BYTES, "a performance report")
    try:
        result = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MidiDancerError(f"{path}: not a JSON report ({exc})") from None
    except RecursionError:
        raise MidiDancerError(f"{path}: not a JSON report (nested too deep)") from None
    if isinstance(result, dict) and isinstance(result.get("rigs"), list) and result["rigs"]:
        names = [str(r.get("rig")) for r in result["rigs"] if isinstance(r, dict)]
        if rig is not None and rig not in names:
            raise MidiDancerError(f"{path}: no rig named {rig!r} (rigs: {', '.join(names)})")
        result = next(r for r in result["rigs"] if isinstance(r, dict) and (rig is None or r.get("rig") == rig))
    elif rig is not None:
        raise MidiDancerError(f"{path}: a report of one rig: --rig is for a report of several")
    motion = result.get("motion") if isinstance(result, dict) else None
    if not isinstance(motion, dict) or not motion.get("t_s"):
        raise MidiDancerError(f"{path}: no motion to draw (a report of `perform --report`, from a show that "
                              "started, has it)")
    try:
        if not isinstance(motion.get("joints"), list) or not motion["joints"]:
            raise ValueError("no joints")
        length = len(motion["t_s"])
        for joint in motion["joints"]:
            if not isinstance(joint, dict):
                raise ValueError("a joint is not a table")
            for series in ("planned_deg", "true_deg"):  # numbers (null where a read failed), as long as t_s
                values = np.asarray(joint[series], dtype=float)
                if values.shape != (length,):
                    raise ValueError(f"joint {str(joint.get('name'))[:40]!r} has series of other lengths than t_s")
            np.asarray(joint.get("limits_deg", []), dtype=float)
        np.asarray(motion["t_s"], dtype=float)
        for times in ("beats_s", "accents_s"):
            motion[times] = np.asarray(motion.get(times, []), dtype=float).reshape(-1).tolist()
        motion["planned"] = printable(str(motion.get("planned", "planned")))[:40]
    except (KeyError, TypeError, ValueError) as exc:
        raise MidiDancerError(f"{path}: a broken motion record ({exc})") from None
    return result
