"""The built-in synth: the song's MIDI messages played by FluidSynth on the machine's sound card.

`open_synth` starts a FluidSynth synthesiser (pyfluidsynth, on the system's libfluidsynth) with a General
MIDI SoundFont (`robot.media.audio.find_soundfont`) on an audio driver — FluidSynth's default for the platform
(ALSA on Linux, which reaches PulseAudio or PipeWire through ALSA's default device), or the one named
(`jack`, `pulseaudio`, `coreaudio`, …). The result is a port like mido's output (`send`, `reset`,
`close`), so `MidiPlayer` plays it exactly as it plays a MIDI port.

Sound leaves the synth later than the message: `latency_s` is the audio driver's buffer — FluidSynth's
`audio.periods × audio.period-size` samples for a buffered driver (16 × 64 at 44.1 kHz: 23 ms), and for
JACK a period (a message waits for the cycle that renders it) plus JACK's playback latency, read from the
server. The performer sends the music that much early. These are the buffers' sizes, not a measurement at
the speaker (no sound card was at hand to measure one), and what a sound server adds behind ALSA's
default device is not known here: `--audio-offset` adjusts what is left.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mido

from ..media.audio import AudioError, NoSoundCard, find_soundfont
from .ports import c_stderr_silenced

GAIN = 0.5  # FluidSynth's output gain (0–10; its own default 0.2 is quiet for one song's voices)
CHANNELS = 16


@dataclass
class SynthOutput:
    """A FluidSynth synthesiser playing on an audio driver, sent to like a mido output port."""

    synth: Any  # fluidsynth.Synth
    driver: Any  # the fluid_audio_driver_t pointer
    driver_name: str
    soundfont: Path
    latency_s: float  # from a message to its sound leaving the machine (the audio path's buffers)

    def send(self, message: mido.Message) -> None:
        """Play one MIDI message (note on/off, control and program change, pitch bend; others are not heard)."""
        kind, synth = message.type, self.synth
        if kind == "note_on":
            synth.noteon(message.channel, message.note, message.velocity)  # velocity 0 is a note off
        elif kind == "note_off":
            synth.noteoff(message.channel, message.note)
        elif kind == "control_change":
            synth.cc(message.channel, message.control, message.value)
        elif kind == "program_change":
            synth.program_change(message.channel, message.program)
        elif kind == "pitchwheel":
            synth.pitch_bend(message.channel, message.pitch)  # −8192…8191, 0 = centre (as mido's)

    def reset(self) -> None:
        """All sound off on every channel (a stopped show leaves no note hanging)."""
        for channel in range(CHANNELS):
            self.synth.all_sounds_off(channel)

    def close(self) -> None:
        """Stop the audio driver and free the synth."""
        import fluidsynth

        with contextlib.suppress(Exception):
            self.reset()
        if self.driver:
            fluidsynth.delete_fluid_audio_driver(self.driver)
            self.driver = None
        with contextlib.suppress(Exception):
            _free(self.synth)

    def describe(self) -> str:
        return f"FluidSynth on {self.driver_name} ({self.soundfont.name}, {self.latency_s * 1000:.0f} ms latency)"


def open_synth(soundfont: str | os.PathLike[str] | None = None, driver: str | None = None) -> SynthOutput:
    """FluidSynth playing on `driver` (default: FluidSynth's) with `soundfont` (default: the system's);
    raises AudioError naming what is missing (the library, a SoundFont, a sound card / server)."""
    font = find_soundfont(soundfont)
    os.environ.setdefault("JACK_NO_START_SERVER", "1")  # JACK's client would start a server of its own
    try:  # pyfluidsynth prints where it found the library when $CI is set, and C libraries their own lines
        with c_stderr_silenced(), contextlib.redirect_stdout(io.StringIO()):
            import fluidsynth
    except (ImportError, OSError) as exc:
        raise AudioError(f"the built-in synth needs FluidSynth's library ({exc}): apt install libfluidsynth3 "
                         "(macOS: brew install fluid-synth) and pip install pyfluidsynth") from None
    synth = fluidsynth.Synth(gain=GAIN, **{"audio.jack.id": "midi-dancer", "audio.jack.autoconnect": 1})
    name = driver or synth.get_setting("audio.driver")
    synth.setting("audio.driver", name)
    with c_stderr_silenced():  # ALSA and JACK print their own lines when there is no device
        handle = fluidsynth.new_fluid_audio_driver(synth.settings, synth.synth)
    if not handle:
        _free(synth)
        raise NoSoundCard(f"no sound card: FluidSynth could not start its {name!r} audio driver")
    output = SynthOutput(synth, handle, name, font, _latency_s(synth, name))
    if synth.sfload(str(font), 1) < 0:
        output.close()
        raise AudioError(f"{font}: FluidSynth could not load this SoundFont")
    return output


def _free(synth: Any) -> None:
    """Free a pyfluidsynth Synth made without its own driver (`Synth.delete` would free one it never made)."""
    import fluidsynth

    fluidsynth.delete_fluid_synth(synth.synth)
    fluidsynth.delete_fluid_settings(synth.settings)


def _latency_s(synth: Any, driver: str) -> float:
    """The audio path's latency (s): JACK's, read from the server, else FluidSynth's buffer."""
    if driver == "jack":
        jack = jack_latency_s()
        if jack is not None:
            return jack
    rate = float(synth.get_setting("synth.sample-rate"))
    return int(synth.get_setting("audio.periods")) * int(synth.get_setting("audio.period-size")) / rate


class _LatencyRange(ctypes.Structure):
    _fields_ = [("min", ctypes.c_uint32), ("max", ctypes.c_uint32)]


def jack_latency_s(playback_port: str = "system:playback_1") -> float | None:
    """From a message to the speaker on the running JACK server (s): one period (at most, a message waits
    for the cycle that renders it) plus the playback port's latency; None when libjack or a server is
    missing. (JACK-Client, the Python binding, has no latency call: libjack's C API.)"""
    path = ctypes.util.find_library("jack")
    if path is None:
        return None
    jack = ctypes.CDLL(path)
    jack.jack_client_open.restype = ctypes.c_void_p
    jack.jack_port_by_name.restype = ctypes.c_void_p
    for function in ("jack_get_buffer_size", "jack_get_sample_rate"):
        getattr(jack, function).restype = ctypes.c_uint32
        getattr(jack, function).argtypes = [ctypes.c_void_p]
    jack.jack_port_by_name.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
    jack.jack_port_get_latency_range.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_LatencyRange)]
    jack.jack_client_close.argtypes = [ctypes.c_void_p]
    status = ctypes.c_int(0)
    with c_stderr_silenced():
        client = jack.jack_client_open(b"midi-dancer-latency", 0x01, ctypes.byref(status))  # JackNoStartServer
    if not client:
        return None
    try:
        period, rate = jack.jack_get_buffer_size(client), jack.jack_get_sample_rate(client)
        playback = _LatencyRange(0, 0)
        port = jack.jack_port_by_name(client, playback_port.encode())
        if port:
            jack.jack_port_get_latency_range(port, 1, ctypes.byref(playback))  # JackPlaybackLatency
        return (period + playback.max) / rate if rate else None
    finally:
        jack.jack_client_close(client)
