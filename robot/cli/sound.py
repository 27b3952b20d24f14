"""`--audio OUT.wav|OUT.flac` and `--soundfont FILE` (animate, perform): the song's sound beside the motion."""

from __future__ import annotations

import argparse

import mido

from .paths import checked_output


def add_audio_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--audio", metavar="OUT.wav|OUT.flac",
                        help="also render the song's sound (FluidSynth with a General MIDI SoundFont)")
    parser.add_argument("--soundfont", metavar="FILE.sf2", help="the SoundFont for --audio (default: the system's)")


def check_audio_options(args: argparse.Namespace) -> None:
    """The --audio path is writable with its extension, and --soundfont is not given alone (before any work)."""
    from midi_dancer.planner.errors import MidiDancerError

    if args.soundfont and not args.audio:
        raise MidiDancerError("--soundfont needs --audio OUT.wav")
    checked_output(args, args.audio, (".wav", ".flac"))
    if args.soundfont:
        from ..audio import find_soundfont

        find_soundfont(args.soundfont)


def write_audio(args: argparse.Namespace, midi: mido.MidiFile) -> None:
    """Render the song's sound to --audio, when given, and say so."""
    if not args.audio:
        return
    from ..audio import find_soundfont, render_audio

    font = find_soundfont(args.soundfont)
    out = render_audio(midi, args.audio, font)
    print(f"wrote {out}: the song's sound ({font.name})")
