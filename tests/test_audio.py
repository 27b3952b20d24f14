"""The song's sound (robot/media/audio.py, `--audio`): FluidSynth renders every note at its time."""

import shutil
import wave

import mido
import numpy as np
import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.media.audio import AudioError, find_soundfont, render_audio


def _soundfont_or_skip():
    if shutil.which("fluidsynth") is None:
        pytest.skip("FluidSynth is not installed (apt install fluidsynth)")
    try:
        return find_soundfont()
    except AudioError as exc:
        pytest.skip(str(exc))


def clicks(times_s: list[float]) -> mido.MidiFile:
    """Side-stick hits (drum channel: a sharp attack) at the given times, at 120 BPM."""
    midi = mido.MidiFile(ticks_per_beat=480)
    track = mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=500000)])
    midi.tracks.append(track)
    now = 0
    for t in times_s:
        tick = round(t * 960)
        track.append(mido.Message("note_on", channel=9, note=37, velocity=100, time=tick - now))
        track.append(mido.Message("note_off", channel=9, note=37, velocity=0, time=48))
        now = tick + 48
    return midi


def read_wav(path):
    with wave.open(str(path)) as w:
        rate, frames = w.getframerate(), w.readframes(w.getnframes())
        channels = w.getnchannels()
    return rate, np.frombuffer(frames, np.int16).reshape(-1, channels).astype(np.float64).mean(axis=1)


def test_note_onsets_in_the_sound_are_the_songs_within_5_ms(tmp_path):
    font = _soundfont_or_skip()
    times = [0.25 + 0.5 * k + 0.013 * (k % 3) for k in range(16)]  # not on the block grid
    out = render_audio(clicks(times), tmp_path / "clicks.wav", font)
    rate, signal = read_wav(out)
    level = np.abs(signal)
    for t in times:
        before = level[int((t - 0.1) * rate) : int((t - 0.01) * rate)]
        window = level[int((t - 0.01) * rate) : int((t + 0.1) * rate)]
        threshold = np.percentile(before, 99) + 0.02 * (window.max() - np.percentile(before, 99))
        onset = (int((t - 0.01) * rate) + int(np.argmax(window > threshold))) / rate
        assert abs(onset - t) <= 0.005, f"note at {t:.3f} s sounds at {onset:.4f} s"


def test_the_sound_lasts_the_song(tmp_path):
    font = _soundfont_or_skip()
    midi = clicks([0.5, 3.0, 6.0])
    rate, signal = read_wav(render_audio(midi, tmp_path / "song.wav", font))
    assert midi.length <= len(signal) / rate <= midi.length + 3.0  # plus the last note's release


def test_animate_and_perform_write_the_sound(tmp_path, capsys):
    _soundfont_or_skip()
    wav, flac = tmp_path / "air.wav", tmp_path / "air.flac"
    assert main(["animate", "--audio", str(wav)]) == 0
    assert main(["animate", "--audio", str(flac), "-o", str(tmp_path / "air.bvh")]) == 0
    assert wav.read_bytes()[:4] == b"RIFF" and flac.read_bytes()[:4] == b"fLaC"
    assert "the song's sound" in capsys.readouterr().out


def test_bad_sound_options_are_one_line(tmp_path, capsys, monkeypatch):
    assert main(["animate", "--audio", str(tmp_path / "x.mp3")]) == 2
    assert "must end in .wav or .flac" in capsys.readouterr().err
    assert main(["animate", "--audio", str(tmp_path / "x.wav"), "--soundfont", str(tmp_path / "none.sf2")]) == 2
    assert "none.sf2: no such SoundFont file" in capsys.readouterr().err
    text = tmp_path / "notes.sf2"
    text.write_text("not a soundfont")
    assert main(["animate", "--audio", str(tmp_path / "x.wav"), "--soundfont", str(text)]) == 2
    assert "notes.sf2: not a SoundFont" in capsys.readouterr().err and not (tmp_path / "x.wav").exists()
    assert main(["animate", "-o", str(tmp_path / "x.bvh"), "--soundfont", "x.sf2"]) == 2
    assert "--soundfont needs --audio" in capsys.readouterr().err
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(AudioError, match="needs FluidSynth: apt install fluidsynth"):
        render_audio(clicks([0.5]), tmp_path / "x.wav")
    assert not (tmp_path / "x.wav").exists()


def _streams(path) -> dict[str, float]:
    import subprocess

    probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=codec_type,duration", "-of",
                            "compact=p=0:nk=1", str(path)], capture_output=True, text=True, check=True)
    return {kind: float(duration) for kind, duration in (line.split("|") for line in probe.stdout.split())}


def test_an_mp4_preview_carries_the_songs_sound(tmp_path, capsys):
    _soundfont_or_skip()
    if shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None:
        pytest.skip("ffmpeg is not installed")
    out = tmp_path / "air.mp4"
    assert main(["animate", "--preview", str(out), "--seconds", "2"]) == 0
    assert "with the song's sound" in capsys.readouterr().out
    streams = _streams(out)
    assert streams["video"] == pytest.approx(2.0, abs=1 / 15)  # the song's length, within a frame
    assert streams["audio"] == pytest.approx(streams["video"], abs=1 / 15)


@pytest.mark.parametrize("velocity", [20, 127])
def test_the_sound_is_normalised_and_ends_when_the_song_has_died_away(tmp_path, velocity):
    """Peak at −1 dBFS however quietly the song plays (FluidSynth's own render peaked at −26 dBFS on the
    bundled song), and no seconds of silence after it (FluidSynth renders ~8 s more)."""
    font = _soundfont_or_skip()
    midi = clicks([0.5, 1.0, 2.0])
    for message in midi.tracks[0]:
        if message.type == "note_on":
            message.velocity = velocity
    out = render_audio(midi, tmp_path / "song.wav", font)
    with wave.open(str(out)) as w:
        samples = np.frombuffer(w.readframes(w.getnframes()), np.int16)
        seconds = w.getnframes() / w.getframerate()
    assert 20 * np.log10(np.abs(samples).max() / 32768) == pytest.approx(-1.0, abs=0.1)
    assert midi.length <= seconds <= midi.length + 1.5, seconds
