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

    if args.soundfont and not args.audio and not str(getattr(args, "preview", "") or "").endswith(".mp4"):
        raise MidiDancerError("--soundfont needs --audio OUT.wav (or a --preview OUT.mp4)")
    checked_output(args, args.audio, (".wav", ".flac"))
    if args.soundfont:
        from ..audio import find_soundfont

        find_soundfont(args.soundfont)


def sound_under_video(args: argparse.Namespace, video: str, midi: mido.MidiFile) -> None:
    """An MP4 preview gets the song's sound; without FluidSynth, a SoundFont or ffmpeg it stays silent and
    one line on stderr says why (the video itself is written)."""
    if not str(video).endswith(".mp4"):
        return
    import sys

    from ..audio import AudioError, add_sound_to_video

    try:
        add_sound_to_video(video, midi, args.soundfont)
        print(f"{video}: with the song's sound")
    except AudioError as silent:
        print(f"midi-dancer: warning: {video} has no sound: {silent}", file=sys.stderr)


def write_audio(args: argparse.Namespace, midi: mido.MidiFile) -> None:
    """Render the song's sound to --audio, when given, and say so."""
    if not args.audio:
        return
    from ..audio import find_soundfont, render_audio

    font = find_soundfont(args.soundfont)
    out = render_audio(midi, args.audio, font)
    print(f"wrote {out}: the song's sound ({font.name})")
