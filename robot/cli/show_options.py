"""What a show asks of the command line (perform, stage, and live's Link): the ShowRequest its options
make, --link, --link-start, one bus per rig, a --record file per rig."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from midi_dancer.planner.errors import MidiDancerError

from ..rig import Rig
from ..show.request import ShowRequest
from ..timing.link import LinkSession, link_available

DISCOVERY_S = 1.0  # a peer joining waits this long for the session's other peers (a DAW answers in ~0.2 s)


def show_request(args: argparse.Namespace, rigs: int, **song_options) -> ShowRequest:
    """The show the options `perform` and `stage` share ask for — the edge below which no namespace goes;
    `song_options`: perform's own (`melody_track`, `rhythm_track`, `stream`: ShowRequest's fields)."""
    return ShowRequest(port=args.port, sim=args.sim, physics=args.physics, faults=args.faults, record=args.record,
                       rigs=rigs, latency_compensation=not args.no_latency, audio_offset_s=args.audio_offset / 1000.0,
                       hold=args.hold, link=args.link, link_start_on_play=args.link_start == "play",
                       progress=not args.quiet, **song_options)


def add_link_options(parser: argparse.ArgumentParser, song: bool = True) -> None:
    """--link (and, for a song, --link-start)."""
    parser.add_argument("--link", action="store_true",
                        help="join the Ableton Link session on this network: its tempo and beat"
                             + (" (docs/show.md)" if not song else ", the song on its bar lines (docs/show.md)"))
    if song:
        parser.add_argument("--link-start", choices=("play", "bar"), default="play",
                            help="with --link: start on the bar the session's transport starts on (play, the "
                                 "default: press play in the DAW) or on the next bar line (bar)")


def check_show_options(args: argparse.Namespace) -> None:
    """--link-start needs --link; several rigs take their ports from their rig files and stream dense."""
    several = len(args.rig or []) > 1
    if args.link and not link_available():  # before the planning: one line, nothing done
        raise MidiDancerError("--link needs the aalink package: pip install 'midi-dancer[link]'")
    if args.link_start != "play" and not args.link:
        raise MidiDancerError("--link-start needs --link")
    if several and args.port:
        raise MidiDancerError("--port names one bus: with several --rig, each rig file's [bus] port is used")
    if (several or args.link) and args.stream == "profiled":
        raise MidiDancerError("--stream profiled times the servos' own profiles at the song's tempo: several rigs "
                              "and --link stream dense frames")


def check_rig_ports(rigs: list[Rig], args: argparse.Namespace) -> None:
    """Two rigs on one serial port would be two controllers on one bus: refused (names differ too,
    for their reports and records)."""
    names = [rig.name for rig in rigs]
    if len(set(names)) < len(names):
        raise MidiDancerError(f"two rigs are named {_repeated(names)!r}: give each rig file its own name")
    if args.sim:
        return
    ports = [str(Path(rig.port).resolve()) if rig.port.startswith("/") else rig.port for rig in rigs]
    if len(set(ports)) < len(ports):
        port = _repeated(ports)
        both = [rig.name for rig, p in zip(rigs, ports, strict=True) if p == port]
        raise MidiDancerError(f"rigs {' and '.join(both)} are both on {port}: one bus per rig (two controllers "
                              "cannot share a port)")


def _repeated(items: list[str]) -> str:
    return next(item for item in items if items.count(item) > 1)


@contextlib.contextmanager
def link_session(args: argparse.Namespace, song=None) -> Iterator[LinkSession | None]:
    """The Link session with --link (None without), joined at the song's tempo when this peer is alone."""
    if not args.link:
        yield None
        return
    bpm = float(song.tempo.bpm()[0]) if song is not None else 120.0
    with LinkSession(bpm) as session:
        deadline = time.monotonic() + DISCOVERY_S  # the session's peers first: their tempo, not ours
        while session.state().peers == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        state = session.state()
        print(f"link: joined, {state.peers} other peer(s), {state.tempo_bpm:.1f} BPM", file=sys.stderr)
        yield session
