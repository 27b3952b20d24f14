"""Arguments shared by several commands, and loading the song they name."""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.music import GRID, Song, load_song, song_from_midi
from planner.music.demo import demo_midi
from planner.style import PRESETS, Style, StyleError, preset, style_from_toml

DEMO_SOURCE = "<bundled demo: Bach, Air BWV 1068>"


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


def song_from_args(args: argparse.Namespace) -> Song:
    """The song the command names, or the bundled demo song."""
    if args.song is None:
        return song_from_midi(demo_midi(), DEMO_SOURCE)
    return load_song(args.song)


def add_style_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--style", default="default", metavar="NAME|FILE.toml",
                        help=f"style preset ({', '.join(PRESETS)}) or a TOML style file (default: default)")


def style_from_args(args: argparse.Namespace) -> Style:
    """The preset or TOML style file the command names."""
    name = args.style
    if name in PRESETS:
        return preset(name)
    path = Path(name)
    if not path.is_file():
        raise StyleError(f"{path}: no such style file (presets: {', '.join(PRESETS)})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StyleError(f"{path}: cannot read ({exc})") from None
    return style_from_toml(text, str(path))


def add_song_command(
    sub: argparse._SubParsersAction, name: str, help: str, handler, *, style: bool = False, json: bool = True
) -> argparse.ArgumentParser:
    """A subcommand on one song: the SONG argument, track options, optionally --style and --json."""
    parser = sub.add_parser(name, help=help)
    add_song_argument(parser)
    add_track_options(parser)
    if style:
        add_style_option(parser)
    if json:
        add_json_option(parser)
    parser.set_defaults(handler=handler)
    return parser
