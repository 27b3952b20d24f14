"""What a show asks of the command line (perform, stage, and live's Link): the ShowRequest its options
make, --link and --link-start and their checks, the Link session joined (robot/timing/link.py)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator

from midi_dancer.errors import MidiDancerError

from ..show.request import ShowRequest
from ..timing.link import LinkSession, joined_session, link_available


def show_request(args: argparse.Namespace, rigs: int, **song_options) -> ShowRequest:
    """The show the options `perform` and `stage` share ask for — the edge below which no namespace goes;
    `song_options`: perform's own (`melody_track`, `rhythm_track`, `stream`: ShowRequest's fields)."""
    return ShowRequest(port=args.port, sim=args.sim, physics=args.physics, variant=args.variant,
                       faults=args.faults, record=args.record,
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


@contextlib.contextmanager
def link_session(args: argparse.Namespace, song=None) -> Iterator[LinkSession | None]:
    """The Link session with --link (None without), joined at the song's tempo when this peer is alone."""
    if not args.link:
        yield None
        return
    with joined_session(float(song.tempo.bpm()[0]) if song is not None else 120.0) as session:
        state = session.state()
        print(f"link: joined, {state.peers} other peer(s), {state.tempo_bpm:.1f} BPM", file=sys.stderr)
        yield session
