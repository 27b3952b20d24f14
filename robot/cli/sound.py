"""The song's sound beside the motion: `--audio OUT.wav|OUT.flac` and `--soundfont FILE` (animate, perform),
and perform's music — to a MIDI output (`--midi-out`), else the built-in synth on the sound card."""

from __future__ import annotations

import argparse
import sys

import mido

from .paths import checked_output


def add_audio_options(parser: argparse.ArgumentParser, soundfont: bool = True) -> None:
    """--audio OUT.wav|OUT.flac, and --soundfont unless the music options (`add_music_options`) have it."""
    parser.add_argument("--audio", metavar="OUT.wav|OUT.flac",
                        help="also render the song's sound (FluidSynth with a General MIDI SoundFont)")
    if soundfont:
        add_soundfont_option(parser)


def add_soundfont_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--soundfont", metavar="FILE.sf2",
                        help="the SoundFont for the song's sound (default: the system's General MIDI one)")


def add_music_options(parser: argparse.ArgumentParser) -> None:
    """A show's music (perform, stage): --midi-out, --sound-driver, --soundfont, --no-music, --audio-offset."""
    from .common import number

    add_soundfont_option(parser)
    parser.add_argument("--midi-out", metavar="NAME",
                        help="MIDI output for the music (`midi-dancer ports`; default: the built-in synth)")
    parser.add_argument("--sound-driver", metavar="NAME",
                        help="the built-in synth's audio driver: alsa, pulseaudio, jack, coreaudio, … "
                             "(default: FluidSynth's for this system)")
    parser.add_argument("--no-music", action="store_true", help="perform silently")
    parser.add_argument("--audio-offset", type=number(-10_000, 10_000, "ms"), default=0.0, metavar="MS",
                        help="shift the music (ms; later when positive)")


def open_music(args: argparse.Namespace, warn=lambda text: print(text, file=sys.stderr),
               hear_it: str = "`--audio out.wav` to hear it"):
    """Where a show's music goes: the --midi-out port; else the built-in synth (FluidSynth on the sound
    card, its latency made up for by the player); else the first MIDI output, with one line saying so;
    else nothing, with one short line saying why and what to do (`hear_it`, and `--no-music`). None with
    --no-music."""
    from ..media.audio import AudioError, NoSoundCard
    from ..midi.ports import open_output
    from ..midi.synth import open_synth

    if args.no_music:
        return None
    if args.midi_out:
        return open_output(args.midi_out, warn)
    try:
        synth = open_synth(args.soundfont, args.sound_driver)
    except AudioError as no_synth:
        if args.sound_driver:  # asked for by name: its failure is the error
            raise
        why = "no sound card" if isinstance(no_synth, NoSoundCard) else f"no built-in synth ({no_synth})"
    else:
        print(f"music: {synth.describe()}", file=sys.stderr)
        return synth
    port = open_output(None, lambda _text: None)
    if port is None:
        if getattr(args, "audio", None):
            hear_it = f"{args.audio} gets the sound"
        warn(f"midi-dancer: warning: {why}: performing silently — {hear_it}, `--no-music` to hush this")
    else:
        warn(f"music: the MIDI output {port.name!r} ({why} for the built-in synth)")
    return port


def check_audio_options(args: argparse.Namespace, synth: bool = False) -> None:
    """The --audio path is writable with its extension, and --soundfont is not given alone (before any
    work) — it may be, for the built-in `synth`."""
    from midi_dancer.errors import MidiDancerError

    alone = not args.audio and not str(getattr(args, "preview", "") or "").endswith(".mp4")
    if args.soundfont and alone and not synth:
        raise MidiDancerError("--soundfont needs --audio OUT.wav (or a --preview OUT.mp4)")
    if synth:
        _check_sound_driver(args)
    checked_output(args, args.audio, (".wav", ".flac"))
    _check_soundfont(args)


def check_music_options(args: argparse.Namespace) -> None:
    """The music options (`add_music_options`) agree: --sound-driver only for the built-in synth, and a
    --soundfont that exists (before any work)."""
    _check_sound_driver(args)
    _check_soundfont(args)


def _check_sound_driver(args: argparse.Namespace) -> None:
    from midi_dancer.errors import MidiDancerError

    if args.sound_driver and (args.no_music or args.midi_out):
        raise MidiDancerError("--sound-driver is for the built-in synth: not with --midi-out or --no-music")


def _check_soundfont(args: argparse.Namespace) -> None:
    if args.soundfont:
        from ..media.audio import find_soundfont

        find_soundfont(args.soundfont)


def sound_under_video(args: argparse.Namespace, video: str, midi: mido.MidiFile) -> None:
    """An MP4 preview gets the song's sound; without FluidSynth, a SoundFont or ffmpeg it stays silent and
    one line on stderr says why (the video itself is written)."""
    if not str(video).endswith(".mp4"):
        return
    from ..media.audio import AudioError, add_sound_to_video

    try:
        add_sound_to_video(video, midi, args.soundfont)
        print(f"{video}: with the song's sound")
    except AudioError as silent:
        print(f"midi-dancer: warning: {video} has no sound: {silent}", file=sys.stderr)


def write_audio(args: argparse.Namespace, midi: mido.MidiFile) -> None:
    """Render the song's sound to --audio, when given, and say so."""
    if not args.audio:
        return
    from ..media.audio import find_soundfont, render_audio

    font = find_soundfont(args.soundfont)
    out = render_audio(midi, args.audio, font)
    print(f"wrote {out}: the song's sound ({font.name})")
