"""What `perform`, `live` and `stage` share on the command line: their bus options and their checks. The
show itself — the bus, the simulator, the signals that stop it, the report — is robot/show/session.py."""

from __future__ import annotations

import argparse

from midi_dancer.errors import MidiDancerError

from ..sim import parse_faults
from .common import add_rig_option, add_twin_options, check_twin_options
from .paths import checked_output


def add_bus_options(parser: argparse.ArgumentParser, sim_help: str, quiet_help: str,
                    several_rigs: bool = False, outputs: bool = True) -> None:
    """--rig (repeatable with `several_rigs`), --port | --sim, --no-latency, --hold, --faults, --record and
    --report (unless not `outputs`: then both are None), --quiet."""
    add_rig_option(parser, several_rigs)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--port", metavar="DEV", help="serial port of the bus (default: the rig file's)")
    where.add_argument("--sim", action="store_true", help=sim_help)
    parser.add_argument("--no-latency", action="store_true", help="do not send commands ahead by the rig's latency")
    parser.add_argument("--hold", action="store_true", help="keep torque on at the end")
    add_twin_options(parser)
    parser.add_argument("--faults", metavar="SPEC", help="with --sim: faults to inject (docs/simulator.md)")
    if outputs:
        parser.add_argument("--record", metavar="FILE.npz", help="with --sim: keep the simulator's 1 kHz truth")
        parser.add_argument("--report", metavar="FILE.json", help="write the report as JSON")
    else:
        parser.set_defaults(record=None, report=None)
    parser.add_argument("--quiet", action="store_true", help=quiet_help)


def check_sim_options(args: argparse.Namespace) -> None:
    """--faults and --record need --sim, and the fault plan must parse; the --record and --report files
    must be writable where they are asked for, with their own extension, and not one of the command's
    inputs (found out before the planning and the show, not after them)."""
    if (args.faults or args.record) and not args.sim:
        raise MidiDancerError("--faults and --record need --sim")
    check_twin_options(args)
    parse_faults(args.faults)  # a bad plan is one line now; bus_session parses it again (a few bytes)
    checked_output(args, args.record, (".npz",))
    checked_output(args, args.report, (".json",))
