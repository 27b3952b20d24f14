"""`midi-dancer sim`: serve a rig's servos on a pseudo-terminal, as if it were /dev/ttyUSB0."""

from __future__ import annotations

import argparse
import json
import sys

from midi_dancer.planner.music.song import MAX_SONG_SECONDS

from ..rig import load_rig
from ..show.session import stop_on_signals
from ..sim import PtyServer, Recorder, parse_faults, simulated_bus
from .commands import summary
from .common import add_rig_option, add_twin_options, check_twin_options, number
from .paths import checked_output


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("sim", help=summary("sim"))
    add_rig_option(parser)
    parser.add_argument("--faults", metavar="SPEC|FILE.toml",
                        help="faults to inject, e.g. drop=0.01,corrupt=0.005,silent=2@5.0,overload=1@4 "
                             "(see docs/simulator.md)")
    parser.add_argument("--record", metavar="FILE.npz", help="record every instruction and 1 kHz positions")
    parser.add_argument("--no-wire-time", action="store_true", help="answer at once (no baud-rate timing)")
    add_twin_options(parser, after_sim=False)
    parser.add_argument("--json", action="store_true",
                        help="print what is served as one JSON line (port, rig, servos, model), then serve")
    parser.add_argument("--duration", type=number(0.1, MAX_SONG_SECONDS, "s"), metavar="S",
                        help="stop after S seconds (default: Ctrl-C)")
    parser.set_defaults(handler=run_sim, sim=True)  # (it is the simulator: --physics needs nothing more)


def run_sim(args: argparse.Namespace) -> int:
    checked_output(args, args.record, (".npz",))
    rig = load_rig(args.rig)
    recorder = Recorder() if args.record else None
    check_twin_options(args)
    sim = simulated_bus(rig, args.physics, args.variant, faults=parse_faults(args.faults), recorder=recorder,
                        wire_time=not args.no_wire_time)
    server = PtyServer(sim).start()
    ids = ", ".join(f"{j.servo_id} {j.model.name}" for j in rig.joints)
    try:
        # Ctrl-C or SIGTERM: stop serving, keep the record. Handled before the port is printed: a
        # program that reads the port line and then sends SIGTERM must not find the default handler.
        with stop_on_signals() as stop:
            model = "physical twin" if args.physics else "ideal servos"
            if args.variant is not None:
                model += f", variant {args.variant} (robot/sim/variant.py)"
            if args.json:
                print(json.dumps({"port": server.path, "rig": rig.name, "source": rig.source, "baud": rig.baud,
                                  "model": "physics" if args.physics else "ideal", "variant": args.variant,
                                  "servos": [{"id": j.servo_id, "model": j.model.name, "joint": j.name}
                                             for j in rig.joints]}), flush=True)
            else:
                print(f"simulating {rig.name} ({len(rig.joints)} servos: {ids}; {model}) at {rig.baud} baud")
                print(f"port: {server.path}", flush=True)
            print("Ctrl-C to stop" if args.duration is None else f"serving for {args.duration:g} s", file=sys.stderr)
            stop.wait(args.duration)
    finally:
        server.stop()
        if recorder is not None:
            saved = recorder.save(args.record, server.started_at)
            print(f"recorded {len(recorder.instructions)} instructions to {saved}")
    return 0
