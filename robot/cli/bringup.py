"""Rig bring-up commands: `midi-dancer scan` (more arrive with calibration)."""

from __future__ import annotations

import argparse

from planner.errors import MidiDancerError
from robot.cli.output import format_table, print_json
from robot.dynamixel.scan import ALL_BAUDS, scan


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scan", help="find every servo on a port: ID, model, firmware, baud, state")
    parser.add_argument("--port", required=True, metavar="DEV", help="serial port, e.g. /dev/ttyUSB0")
    parser.add_argument("--baud", default="57600,1000000", metavar="B1,B2|all",
                        help="baud rates to try (default 57600,1000000; 'all' for every Dynamixel rate)")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.set_defaults(handler=run_scan)


def parse_bauds(text: str) -> tuple[int, ...]:
    if text.strip().lower() == "all":
        return ALL_BAUDS
    try:
        bauds = tuple(int(part) for part in text.split(","))
    except ValueError:
        bauds = ()
    if not bauds or any(b not in ALL_BAUDS for b in bauds):
        raise MidiDancerError(f"--baud: expected rates from {', '.join(map(str, ALL_BAUDS))} or 'all', got {text!r}")
    return bauds


def run_scan(args: argparse.Namespace) -> int:
    bauds = parse_bauds(args.baud)
    found = scan(args.port, bauds)
    if args.json:
        print_json({"port": args.port, "bauds": list(bauds), "servos": [s.as_dict() for s in found]})
        return 0
    if not found:
        print(f"{args.port}: no servo answered at {', '.join(map(str, bauds))} baud")
        return 1
    rows = [(s.servo_id, s.model, s.firmware, s.baud, s.position_ticks, s.voltage_v, s.temperature_c, s.errors)
            for s in found]
    print(format_table(("ID", "model", "firmware", "baud", "position", "volts", "°C", "errors"), rows))
    return 0
