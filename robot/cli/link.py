"""`midi-dancer link`: join the Ableton Link session and show it (peers, tempo, beat, transport); set
its tempo or start/stop its transport — a conductor when there is no DAW, and a check that the robots'
machines see the session."""

from __future__ import annotations

import argparse
import sys
import time

from midi_dancer.planner.music.timing import MAX_BPM, MIN_BPM

from ..show.session import stop_on_signals
from ..timing.link import DISCOVERY_S, LinkSession
from .commands import summary
from .common import number


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("link", help=summary("link"))
    parser.add_argument("--tempo", type=number(MIN_BPM, MAX_BPM, "bpm"), metavar="BPM",
                        help="set the session's tempo (every peer follows)")
    transport = parser.add_mutually_exclusive_group()
    transport.add_argument("--play", action="store_true", help="start the session's transport on the next bar line")
    transport.add_argument("--stop", action="store_true", help="stop the session's transport")
    parser.add_argument("--quantum", type=number(1, 32, "beats"), default=4.0, metavar="BEATS",
                        help="beats per bar (default 4)")
    parser.add_argument("--for", dest="duration", type=number(0, 86_400, "s"), metavar="S",
                        help="stay this long (default: until Ctrl-C)")
    parser.set_defaults(handler=run_link)


def run_link(args: argparse.Namespace) -> int:
    with LinkSession(args.tempo or 120.0, args.quantum) as session, stop_on_signals() as stop:
        stop.wait(DISCOVERY_S)  # join the session's tempo and phase before changing anything
        if args.tempo:
            session.set_tempo(args.tempo)
        if args.play:
            state = session.state()
            stop.wait(max(0.0, state.time_of_beat(state.next_bar(state.at_s)) - time.monotonic()))
            session.set_playing(True)
        elif args.stop:
            session.set_playing(False)
        end = None if args.duration is None else time.monotonic() + args.duration
        tty = sys.stdout.isatty()
        while not stop.is_set() and (end is None or time.monotonic() < end):
            state = session.state()
            line = (f"{state.peers} peer(s), {state.tempo_bpm:6.2f} BPM, beat {state.beat:9.2f} "
                    f"(bar beat {state.beat % state.quantum + 1:4.2f} of {state.quantum:g}), "
                    f"{'playing' if state.playing else 'stopped'}")
            print(("\r" + line + "  ") if tty else line, end="" if tty else "\n", flush=True)
            stop.wait(0.1 if tty else 1.0)
        if tty:
            print()
    return 0
