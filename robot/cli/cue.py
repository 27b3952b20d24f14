"""`midi-dancer cue`: send one signed cue to a `midi-dancer stage` and print its reply (docs/show.md) —
for a desk that cannot sign (QLab's script cue, a shell, a show-control PC)."""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys

from midi_dancer.errors import EXIT_NOT_READY, MidiDancerError

from ..show.cues import sign
from ..show.desk_osc import COMMANDS, PREFIX, STATUS_ADDRESS, encode
from .commands import summary
from .stage import DEFAULT_OSC_PORT, TOKEN_ENVIRONMENT

REPLY_TIMEOUT_S = 3.0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("cue", help=summary("cue"))
    parser.add_argument("command", choices=tuple(COMMANDS), help="the cue")
    parser.add_argument("argument", nargs="?", help="load: the song's path on the stage machine; style: a style; "
                                                    "start: the bar (default 1)")
    parser.add_argument("--host", default="127.0.0.1", help="the stage machine (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=DEFAULT_OSC_PORT, help=f"its OSC port (default {DEFAULT_OSC_PORT})")
    parser.add_argument("--token", metavar="SECRET", help=f"the shared secret (default: ${TOKEN_ENVIRONMENT})")
    parser.set_defaults(handler=run_cue)


def run_cue(args: argparse.Namespace) -> int:
    token = args.token or os.environ.get(TOKEN_ENVIRONMENT)
    if not token:
        raise MidiDancerError(f"a cue is signed with the stage's token: give --token or set ${TOKEN_ENVIRONMENT}")
    kinds, optional = COMMANDS[args.command]
    values: list = []
    if args.argument is not None:
        if not kinds:
            raise MidiDancerError(f"{args.command} takes no argument")
        try:
            values = [kinds[0](args.argument)]
        except ValueError:
            raise MidiDancerError(f"{args.command}: {args.argument!r} is not a {kinds[0].__name__}") from None
    elif len(kinds) > optional:
        raise MidiDancerError(f"{args.command} needs its argument")
    address = PREFIX + args.command
    family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        sock.settimeout(REPLY_TIMEOUT_S)
        try:
            sock.sendto(encode(address, sign(token, address, values)), (args.host, args.port))
            data = sock.recv(65_536)
        except TimeoutError:
            print(f"midi-dancer: error: no reply from {args.host}:{args.port} within {REPLY_TIMEOUT_S:g} s "
                  "(is `midi-dancer stage` running there?)", file=sys.stderr)
            return EXIT_NOT_READY  # the stage is not there (nothing happened)
        except OSError as exc:
            raise MidiDancerError(f"{args.host}:{args.port}: {exc.strerror or exc}") from None
    from pythonosc.osc_message import OscMessage

    reply = OscMessage(data)
    if reply.address == STATUS_ADDRESS:
        print(json.dumps(json.loads(reply.params[0]), indent=2))
        return 0
    command, verdict, text = (list(reply.params) + ["", "", ""])[:3]
    print(f"{command}: {verdict}: {text}")
    return 0 if verdict == "ok" else 2
