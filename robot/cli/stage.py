"""`midi-dancer stage`: the robots wait for cues from a show-control desk over OSC (docs/show.md) — load
a song, choose a style, start at a bar, stop (ramp to rest), report status — and perform each song as
`perform` does (one or several rigs, the built-in synth or a MIDI output, `--link` for a DAW's beat).

Between songs no show runs: the robots are at rest with torque off. A song is loaded (read, planned,
retargeted: seconds to minutes) on a thread of its own, so the desk's cues and Ctrl-C are answered
meanwhile; a `stop` or another `load` cancels it. Ctrl-C (or SIGTERM, SIGHUP, SIGQUIT) stops a song the
safe way and ends the command; a second one during the ramp to rest turns torque off where the robots
are.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import socket
import sys
import time

from midi_dancer.errors import MidiDancerError

from ..show.desk import StageShow
from ..show.desk_osc import StageControl, open_socket, serve_once
from ..show.request import check_rigs
from ..show.session import stop_on_signals
from .bus_options import add_bus_options, check_sim_options
from .commands import summary
from .common import add_style_option, number, rig_paths
from .show_options import add_link_options, link_session, show_request
from .sound import add_music_options, check_music_options, open_music

DEFAULT_OSC_PORT = 9000
TOKEN_ENVIRONMENT = "MIDI_DANCER_OSC_TOKEN"
POLL_S = 0.2  # the control port is looked at this often for a stop request meanwhile


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("stage", help=summary("stage"))
    parser.add_argument("song", nargs="?", metavar="SONG", help="a song to load now (default: none until /load)")
    add_bus_options(parser, sim_help="dry run: every song on the simulated bus", quiet_help="no progress line",
                    several_rigs=True, outputs=False)  # each song's summary goes to the log, how it ended to
    # /midi-dancer/status
    add_style_option(parser)
    add_music_options(parser)
    add_link_options(parser)
    parser.add_argument("--osc-host", default="127.0.0.1", metavar="ADDRESS",
                        help="listen on this address (default 127.0.0.1: this machine only; 0.0.0.0 opens it to "
                             "the network — give a token then)")
    parser.add_argument("--osc-port", type=int, default=DEFAULT_OSC_PORT, metavar="PORT",
                        help=f"UDP port (default {DEFAULT_OSC_PORT})")
    parser.add_argument("--osc-token", metavar="SECRET",
                        help="the desk's shared secret: cues signed with it (`midi-dancer cue`), or on loopback "
                             f"starting with it (default: ${TOKEN_ENVIRONMENT}, if set)")
    parser.add_argument("--for", dest="duration", type=number(0.1, 86_400 * 7, "s"), metavar="S",
                        help="end after S seconds (default: until Ctrl-C)")
    parser.set_defaults(handler=run_stage)


def run_stage(args: argparse.Namespace) -> int:
    check_sim_options(args)
    check_music_options(args)
    if not 1 <= args.osc_port <= 65535:
        raise MidiDancerError(f"--osc-port {args.osc_port}: give 1–65535")
    token = args.osc_token or os.environ.get(TOKEN_ENVIRONMENT) or None
    loopback = is_loopback(args.osc_host)
    if not loopback and token is None:
        raise MidiDancerError(f"--osc-host {args.osc_host} is open to the network: give a token (--osc-token or "
                              f"${TOKEN_ENVIRONMENT}), or anyone on it can start the robots")
    from ..rig import load_rig

    rigs = [load_rig(path) for path in rig_paths(args)]
    check_rigs(rigs, args.sim)
    sock = open_socket(args.osc_host, args.osc_port)
    port = open_music(args, hear_it="`--midi-out NAME` for a synth")
    try:
        with link_session(args) as link, stop_on_signals() as ended:
            stage = StageShow(show_request(args, len(rigs)), rigs, port, link, args.style)
            if args.song:
                print(f"stage: {stage.load(args.song)}", file=sys.stderr)
            control = StageControl(stage, token, log=lambda line: print(line, file=sys.stderr), plain_token=loopback)
            print(f"stage: listening for OSC on {args.osc_host}:{args.osc_port}"
                  + ((" (token required)" if loopback else " (signed cues only)") if token else "")
                  + "; Ctrl-C ends", file=sys.stderr)
            until = None if args.duration is None else time.monotonic() + args.duration
            seen = 0
            while until is None or time.monotonic() < until:
                if ended.count > seen:  # each Ctrl-C also goes to the show (the second: torque off now)
                    seen = ended.count
                    stage.interrupt()
                    if not stage.performing:
                        break
                if (ended.is_set() or stage.failure is not None) and not stage.performing:
                    break
                serve_once(sock, control, POLL_S)
                stage.report_loading()
            stage.interrupt()
            stage.wait()
    finally:
        sock.close()
        if port is not None:
            port.close()
    failure = stage.failure
    if failure is not None:
        raise failure
    return 0


def is_loopback(host: str) -> bool:
    """Whether `host` is this machine only (a name that resolves to loopback addresses only, too)."""
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except (OSError, UnicodeError):
        return False
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)
