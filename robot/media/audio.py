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
import wave
from pathlib import Path

import mido
import numpy as np
from midi_dancer.errors import MidiDancerError

from ..output_file import replacing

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


PEAK_DBFS = -1.0  # the rendered sound is scaled so that its loudest sample is here
MAX_GAIN_DB = 60.0  # … but never raised by more than this (a silent song stays silent)
SILENT_DBFS = -60.0  # after the last sample louder than this, the sound ends (FluidSynth renders seconds more)
TAIL_S = 0.25  # kept after it, faded out
CHUNK_FRAMES = 1 << 20  # frames processed at a time (a long song's sound is never all in memory)


def render_audio(midi: mido.MidiFile, out: str | os.PathLike[str], soundfont: str | os.PathLike[str] | None = None,
                 sample_rate: int = SAMPLE_RATE) -> Path:
    """Render `midi` to `out` (.wav or .flac: 16-bit stereo at `sample_rate` Hz); all or nothing. FluidSynth
    renders 32-bit float; the sound is then normalised (its peak at PEAK_DBFS) and ends where the song's
    last sound has died away (FluidSynth's own render goes on for seconds of silence). FLAC is encoded by
    ffmpeg where it is installed; without it FluidSynth writes the FLAC itself, at the normalised level
    but with its trailing silence."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise AudioError(f"{out}: the sound must end in .wav or .flac")
    program = shutil.which("fluidsynth")
    if program is None:
        raise AudioError(f"rendering the song's sound needs FluidSynth: {INSTALL}")
    font = find_soundfont(soundfont)
    with tempfile.TemporaryDirectory(prefix="midi-dancer-audio-") as folder:
        song, raw = Path(folder) / "song.mid", Path(folder) / "song.raw"
        midi.save(song)

        def fluidsynth(*options: str) -> None:
            done = subprocess.run([program, "-ni", "-q", "-r", str(sample_rate), *options, str(font), str(song)],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                why = (done.stderr or done.stdout).strip().splitlines()[-1:] or [f"exit {done.returncode}"]
                raise AudioError(f"{out}: FluidSynth could not render the song ({why[0]})")

        fluidsynth("-T", "raw", "-O", "float", "-E", "little", "-F", str(raw))
        if not raw.is_file() or raw.stat().st_size < 8:
            raise AudioError(f"{out}: FluidSynth rendered no sound")
        samples = np.memmap(raw, dtype="<f4", mode="r").reshape(-1, 2)
        gain, end = _level_and_end(samples, sample_rate)
        with replacing(out, AudioError) as temporary:
            encoder = shutil.which("ffmpeg") if out.suffix == ".flac" else None
            if out.suffix == ".flac" and encoder is None:
                fluidsynth("-g", f"{min(DEFAULT_GAIN * gain, 10.0):.6f}", "-T", "flac", "-F", str(temporary))
            else:
                wav = temporary if out.suffix == ".wav" else Path(folder) / "song.wav"
                _write_wav(wav, samples[:end], gain, sample_rate)
                if encoder is not None:
                    done = subprocess.run([encoder, "-loglevel", "error", "-y", "-i", str(wav), "-c:a", "flac",
                                           str(temporary)], capture_output=True, text=True)
                    if done.returncode != 0:
                        raise AudioError(f"{out}: ffmpeg could not encode FLAC ({done.stderr.strip()[-200:]})")
        del samples
    return out


DEFAULT_GAIN = 0.2  # FluidSynth's master gain (`-g`) when not given


def _level_and_end(samples: np.ndarray, rate: int) -> tuple[float, int]:
    """The gain that puts the peak at PEAK_DBFS (at most MAX_GAIN_DB), and the frame the sound ends at: TAIL_S
    after the last frame within SILENT_DBFS of the peak (two passes over the samples, a chunk at a time)."""
    chunks = range(0, len(samples), CHUNK_FRAMES)
    peak = max((float(np.abs(samples[k : k + CHUNK_FRAMES]).max(initial=0.0)) for k in chunks), default=0.0)
    if peak <= 0:
        return 1.0, min(len(samples), rate)
    silent, last = peak * 10 ** (SILENT_DBFS / 20), 0
    for start in chunks:
        loud = np.flatnonzero(np.abs(samples[start : start + CHUNK_FRAMES]).max(axis=1) > silent)
        if len(loud):
            last = start + int(loud[-1])
    gain = min(10 ** (PEAK_DBFS / 20) / peak, 10 ** (MAX_GAIN_DB / 20))
    return gain, min(len(samples), last + 1 + int(TAIL_S * rate))


def _write_wav(path: Path, samples: np.ndarray, gain: float, rate: int) -> None:
    """`samples` (frames × 2, float) × `gain` as a 16-bit stereo WAV, the last TAIL_S faded out."""
    fade = min(int(TAIL_S * rate), len(samples))
    with wave.open(str(path), "wb") as file:
        file.setnchannels(2)
        file.setsampwidth(2)
        file.setframerate(rate)
        for start in range(0, len(samples), CHUNK_FRAMES):
            block = np.asarray(samples[start : start + CHUNK_FRAMES], dtype=np.float64) * gain
            into_fade = np.arange(start, start + len(block)) - (len(samples) - fade)
            ramp = np.clip(1.0 - into_fade / max(fade, 1), 0.0, 1.0)[:, None]
            block *= np.where(into_fade[:, None] >= 0, ramp, 1.0)
            file.writeframes((np.clip(block, -1.0, 1.0) * 32767).astype("<i2").tobytes())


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
