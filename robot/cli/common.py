"""Arguments shared by several commands, and loading the song they name."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import mido
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import printable
from midi_dancer.planner.music import GRID, Melody, Song, melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.music.song import read_midi
from midi_dancer.planner.style import PRESETS, Style

from ..rig import DEFAULT_RIG
from ..show.request import named_style
from .commands import summary

DEMO_SOURCE = "<bundled demo: Bach, Air BWV 1068>"


def number(low: float, high: float, unit: str = "", integer: bool = False) -> Callable[[str], float]:
    """An argparse `type`: a finite number (a whole one if `integer`) in low…high, else one line saying so."""
    kind = "a whole number" if integer else "a number"
    where = f"{kind} in {low:g}…{high:g}{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {where}") from None
        if not low <= value <= high:  # also refuses nan
            raise argparse.ArgumentTypeError(f"{text} is not {where}")
        return value

    return parse


def add_song_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("song", nargs="?", help="MIDI file (default: the bundled demo song)")


def add_track_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--melody-track", metavar="T", help="melody track by index or name (default: chosen automatically)"
    )
    parser.add_argument(
        "--rhythm-track",
        metavar="T",
        help=f"rhythm track by index or name, or '{GRID}' for the beat grid (default: the drum track if any)",
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="machine-readable output on stdout")


def midi_from_args(args: argparse.Namespace) -> tuple[mido.MidiFile, Song]:
    """The song the command names (or the bundled demo song), read once: the MIDI file and the Song
    built from it. What was skipped reading it is one warning line each on stderr."""
    if args.song is None:
        midi = demo_midi()
        return midi, song_from_midi(midi, DEMO_SOURCE)
    warnings: list[str] = []
    midi = read_midi(args.song, warnings)
    song = song_from_midi(midi, str(args.song), warnings)
    warn_skipped(song.source, song.warnings)
    return midi, song


def song_from_args(args: argparse.Namespace) -> Song:
    """The song the command names, or the bundled demo song (see `midi_from_args`)."""
    return midi_from_args(args)[1]


def melody_from_args(args: argparse.Namespace, song: Song | None = None) -> tuple[Song, Melody]:
    """The song (or `song`, read already) and its melody, with the tracks the options name (--melody-track,
    --rhythm-track) or chosen automatically."""
    song = song or song_from_args(args)
    return song, melody_of(song, args.melody_track, args.rhythm_track)


def warn_skipped(source: str, warnings: Sequence[str]) -> None:
    """One `midi-dancer: warning:` line per thing skipped while reading `source`."""
    for text in warnings:
        print(f"midi-dancer: warning: {printable(f'{source}: {text}')}", file=sys.stderr)


def add_twin_options(parser: argparse.ArgumentParser, after_sim: bool = True) -> None:
    """--physics (`after_sim`: an option of --sim), and --variant SEED: a twin whose constants the
    controller does not know."""
    parser.add_argument("--physics", action="store_true",
                        help=("with --sim: " if after_sim else "") + "the physical twin (motors, inertia, gravity, "
                        "the servos' PID) instead of ideal servos (docs/simulator.md)")
    parser.add_argument("--variant", type=number(0, 99_999, integer=True), metavar="SEED",
                        help="with --physics: a robot that differs from its rig file — friction, payload, "
                             "masses, supply, motor constants drawn from SEED, never told to the controller "
                             "(docs/simulator.md)")


def check_twin_options(args: argparse.Namespace) -> None:
    """--physics needs --sim, --variant needs --physics."""
    if args.physics and not args.sim:
        raise MidiDancerError("--physics needs --sim")
    if args.variant is not None and not args.physics:
        raise MidiDancerError("--variant needs --physics (a variant of the physical twin)")


def add_option(parser: argparse.ArgumentParser, flag: str, default: str, metavar: str, help: str,
               several: str | None = None) -> None:
    """An option with a default (said in its help); with `several` (what repeating it means, for the
    help) it may be repeated: a list, None when not given."""
    help = f"{help} (default: {default})"
    if several:
        parser.add_argument(flag, action="append", metavar=metavar, help=f"{help}; {several}")
    else:
        parser.add_argument(flag, default=default, metavar=metavar, help=help)


def add_style_option(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """--style; `several`: it may be repeated, one per --rig (a list, None when not given)."""
    add_option(parser, "--style", "default", "NAME|FILE.toml",
               f"style preset ({', '.join(PRESETS)}) or a TOML style file",
               "once for every rig, or once per --rig in their order" if several else None)


def style_from_args(args: argparse.Namespace) -> Style:
    """The preset or TOML style file the command names."""
    return named_style(args.style)


def add_song_command(
    sub: argparse._SubParsersAction, name: str, handler, *, style: bool = False, json: bool = True,
    several_styles: bool = False,
) -> argparse.ArgumentParser:
    """A subcommand on one song: the SONG argument, track options, optionally --style (repeatable with
    `several_styles`) and --json."""
    parser = sub.add_parser(name, help=summary(name))
    add_song_argument(parser)
    add_track_options(parser)
    if style:
        add_style_option(parser, several_styles)
    if json:
        add_json_option(parser)
    parser.set_defaults(handler=handler)
    return parser


def add_rig_option(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """--rig; `several`: it may be repeated (a list, None when not given: use `rig_paths`)."""
    add_option(parser, "--rig", DEFAULT_RIG, "RIG", "rig file, or the name of a default rig",
               "repeat it to drive several robots, each on its own bus, from one song" if several else None)


def rig_paths(args: argparse.Namespace) -> list[str]:
    """The --rig values of a command that takes several (the default rig when none is given)."""
    return list(args.rig or [DEFAULT_RIG])
