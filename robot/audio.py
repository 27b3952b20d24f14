"""The song as sound: a MIDI file rendered to WAV or FLAC by FluidSynth with a General MIDI SoundFont.

FluidSynth's file renderer (`fluidsynth -F OUT`) synthesises the whole song faster than real time, every
note at its time in the file to within FluidSynth's 64-sample block (1.5 ms at 44.1 kHz; the tests find
percussive onsets 2–3 ms after the note-on). The SoundFont is `--soundfont FILE`, else the first found of
the system's usual places (`SOUNDFONT_PLACES`; Debian's `fluid-soundfont-gm` or the small
`timgm6mb-soundfont`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import mido
from midi_dancer.planner.errors import MidiDancerError

from .output_file import replacing

SAMPLE_RATE = 44100
SOUNDFONT_PLACES = (
    "/usr/share/sounds/sf2/default-GM.sf2", "/usr/share/sounds/sf2/FluidR3_GM.sf2",
    "/usr/share/sounds/sf2/TimGM6mb.sf2", "/usr/share/soundfonts/default.sf2", "/usr/share/soundfonts/FluidR3_GM.sf2",
    "/usr/local/share/soundfonts/default.sf2", "/opt/homebrew/share/soundfonts/default.sf2",
    "~/.local/share/soundfonts/default.sf2",
)
FORMATS = {".wav": "wav", ".flac": "flac"}
INSTALL = "apt install fluidsynth fluid-soundfont-gm (macOS: brew install fluid-synth)"


class AudioError(MidiDancerError):
    """No FluidSynth, no SoundFont, or the rendering failed: one line naming what is missing."""


class NoSoundCard(AudioError):
    """The built-in synth found no sound card (or sound server) to play on."""


def find_soundfont(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The SoundFont to use: `explicit` (which must exist), else the first of `SOUNDFONT_PLACES` present."""
    if explicit is not None:
        path = Path(explicit).expanduser()
        if not path.is_file():
            raise AudioError(f"{explicit}: no such SoundFont file")
        with path.open("rb") as file:
            head = file.read(12)
        if head[:4] != b"RIFF" or head[8:12] != b"sfbk":  # SF2 and SF3 are RIFF 'sfbk' files
            raise AudioError(f"{explicit}: not a SoundFont (an .sf2 or .sf3 file)")
        return path
    for place in SOUNDFONT_PLACES:
        path = Path(place).expanduser()
        if path.is_file():
            return path
    raise AudioError(f"no General MIDI SoundFont found (looked in /usr/share/sounds/sf2 and the usual places): "
                     f"give --soundfont FILE.sf2, or {INSTALL}")


def render_audio(midi: mido.MidiFile, out: str | os.PathLike[str], soundfont: str | os.PathLike[str] | None = None,
                 sample_rate: int = SAMPLE_RATE) -> Path:
    """Render `midi` to `out` (.wav or .flac: 16-bit stereo at `sample_rate` Hz); all or nothing."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise AudioError(f"{out}: the sound must end in .wav or .flac")
    program = shutil.which("fluidsynth")
    if program is None:
        raise AudioError(f"rendering the song's sound needs FluidSynth: {INSTALL}")
    font = find_soundfont(soundfont)
    with tempfile.TemporaryDirectory(prefix="midi-dancer-audio-") as folder:
        song = Path(folder) / "song.mid"
        midi.save(song)
        with replacing(out, AudioError) as temporary:
            done = subprocess.run([program, "-ni", "-q", "-r", str(sample_rate), "-T", FORMATS[out.suffix],
                                   "-F", str(temporary), str(font), str(song)], capture_output=True, text=True)
            if done.returncode != 0 or not temporary.is_file() or temporary.stat().st_size == 0:
                why = (done.stderr or done.stdout).strip().splitlines()[-1:] or [f"exit {done.returncode}"]
                raise AudioError(f"{out}: FluidSynth could not render the song ({why[0]})")
    return out


def add_sound_to_video(video: str | os.PathLike[str], midi: mido.MidiFile,
                       soundfont: str | os.PathLike[str] | None = None) -> Path:
    """Put the song's sound under an MP4 (in place, all or nothing): FluidSynth renders it, ffmpeg muxes it
    (AAC), cut to the video's length — both start at the song's time 0."""
    video = Path(video)
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise AudioError(f"{video}: adding the sound needs ffmpeg (apt install ffmpeg)")
    with tempfile.TemporaryDirectory(prefix="midi-dancer-mux-") as folder:
        sound = render_audio(midi, Path(folder) / "song.wav", soundfont)
        with replacing(video, AudioError) as temporary:
            done = subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", str(video), "-i", str(sound),
                                   "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-shortest",
                                   str(temporary)], capture_output=True, text=True)
            if done.returncode != 0:
                why = done.stderr.strip().splitlines()[-1:] or [f"exit {done.returncode}"]
                raise AudioError(f"{video}: ffmpeg could not add the sound ({why[0]})")
    return video
