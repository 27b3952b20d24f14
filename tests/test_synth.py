"""The built-in synth (robot/midi/synth.py): the song played by FluidSynth on a sound card — here JACK's
dummy driver — every note in time; without a sound card, one line."""

import threading
import time

import numpy as np
import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.deadlines import DeadlineClock
from midi_dancer.robot.media.audio import AudioError, NoSoundCard
from midi_dancer.robot.midi.player import MidiPlayer
from midi_dancer.robot.midi.schedule import midi_schedule
from midi_dancer.robot.midi.synth import open_synth

from tests.helpers import short_song
from tests.test_audio import clicks

pytestmark = pytest.mark.realtime


def synth_or_skip(driver=None):
    try:
        return open_synth(driver=driver)
    except AudioError as exc:
        pytest.skip(str(exc))


class JackRecorder:
    """A JACK client recording one input port, each block at its JACK frame (nothing is lost to a late
    Python callback: JACK's -S mode waits for it), with the monotonic time of each cycle's callback."""

    def __init__(self, source: str, seconds: float, wait_s: float = 0.0):
        jack = pytest.importorskip("jack", reason="JACK-Client (pip install JACK-Client) records the sound")
        self.client = jack.Client("midi-dancer-recorder", no_start_server=True)
        self.port = self.client.inports.register("in")
        self.rate = self.client.samplerate
        self.samples = np.zeros(int(seconds * self.rate), np.float32)
        self.first_frame = None
        self.cycles = []  # (frame at the cycle's start, time.monotonic() in its callback)
        self.client.set_process_callback(self._process)
        self.client.activate()
        self.source = source
        if wait_s:  # the source comes later (a command starting its synth): connect when it appears
            self._connecting = threading.Thread(target=self._connect_when_there, args=(wait_s,), daemon=True)
            self._connecting.start()
        else:
            self.client.connect(source, self.port)

    def _connect_when_there(self, wait_s: float) -> None:
        import jack

        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            if self.client.get_ports(self.source):
                try:  # the port is seen before its client is active: connecting may fail at first
                    self.client.connect(self.source, self.port)
                    return
                except jack.JackError:
                    pass
            time.sleep(0.005)

    def _process(self, frames):
        if self.first_frame is None:
            self.first_frame = self.client.last_frame_time
        at = self.client.last_frame_time - self.first_frame
        self.cycles.append((at, time.monotonic()))
        if at + frames <= len(self.samples):
            self.samples[at:at + frames] = self.port.get_array()

    def monotonic_s(self, index: int) -> float:
        """When sample `index` was rendered (s, time.monotonic's clock). The dummy driver's cycles come by
        sleeping: a little slower than its sample rate, its frame counter jumping ahead when it falls
        behind. So a frame's time is that of the cycles near it — the earliest of their callbacks, the
        one least delayed after its cycle's start."""
        frames, called = np.array(self.cycles).T
        near = np.abs(frames - index) <= 0.05 * self.rate
        return float(np.min(called[near] - frames[near] / self.rate) + index / self.rate)

    def close(self):
        self.client.deactivate()
        self.client.close()


def onsets_s(recorder: JackRecorder, gap_s: float = 0.2) -> list[float]:
    """When each sound starts after silence (s, time.monotonic's clock)."""
    level = np.abs(recorder.samples)
    loud = np.flatnonzero(level > 0.02 * level.max())
    starts = [int(loud[0])] + [int(i) for prev, i in zip(loud, loud[1:], strict=False) if i - prev > gap_s * recorder.rate]
    return [recorder.monotonic_s(i) for i in starts]


def test_the_synth_plays_on_a_sound_card_every_note_in_time(jack_sound_card):
    # JACK's dummy driver is the sound card: the live path, end to end — the player's thread, FluidSynth,
    # its audio driver. Every note is heard, in time: within 3 ms of the song's timing (median; max 10).
    synth = synth_or_skip("jack")
    try:
        assert synth.driver_name == "jack" and synth.latency_s == pytest.approx(2 * 256 / 48000)  # wait + playback
        times = [0.25 + 0.4 * k + 0.011 * (k % 3) for k in range(8)]
        recorder = JackRecorder("midi-dancer:left", seconds=5.0)
        try:
            player = MidiPlayer(synth, midi_schedule(clicks(times)), DeadlineClock(time.monotonic() + 0.3)).start()
            player._thread.join(timeout=10)
            time.sleep(0.3)
        finally:
            recorder.close()
    finally:
        synth.close()
    heard = onsets_s(recorder)
    assert len(heard) == len(times), heard
    late_ms = 1000 * (np.array(heard) - np.array(times))  # on a clock of its own: only the spread counts
    errors_ms = np.abs(late_ms - np.median(late_ms))
    assert np.median(errors_ms) <= 3.0 and errors_ms.max() <= 10.0, errors_ms  # margin: a busy machine


def test_a_sound_driver_asked_for_that_cannot_start_is_one_line(capsys):
    pytest.importorskip("fluidsynth", reason="FluidSynth's library is not installed (apt install fluidsynth)")
    status = main(["perform", "--sim", "--quiet", "--sound-driver", "oss"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1, repr(err)
    assert "no sound card: FluidSynth could not start its 'oss' audio driver" in err, err


def test_without_a_sound_card_the_song_performs_with_one_line_saying_why(capsys, monkeypatch, tmp_path):
    def no_card(*_):
        raise NoSoundCard("no sound card: FluidSynth could not start its 'alsa' audio driver")

    monkeypatch.setattr("midi_dancer.robot.midi.synth.open_synth", no_card)
    monkeypatch.setattr("midi_dancer.robot.midi.ports.output_names", lambda: [])
    status = main(["perform", short_song(tmp_path), "--sim", "--quiet"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "warning" in line]
    assert status == 0
    assert lines == ["midi-dancer: warning: no sound card: performing silently — `--audio out.wav` to hear it, "
                     "`--no-music` to hush this"], err


def test_live_rehearsal_with_sound_plays_the_song_on_the_synth(jack_sound_card, capsys):
    synth_or_skip("jack").close()
    recorder = JackRecorder("midi-dancer:left", seconds=20.0, wait_s=15.0)
    try:
        status = main(["live", "--sim", "--from-file", "--duration", "4", "--quiet", "--sound",
                       "--sound-driver", "jack"])
    finally:
        recorder.close()
    err = capsys.readouterr().err
    assert status == 0, err
    assert "sound: FluidSynth on jack" in err
    level = np.abs(recorder.samples)
    assert level.max() > 0.01 and (level > 0.01).sum() > recorder.rate  # over a second of sound: the song


@pytest.mark.parametrize("other", [["--no-music"], ["--midi-out", "Some Synth"]])
def test_a_sound_driver_beside_another_music_choice_is_one_line(capsys, other):
    assert main(["perform", "--sim", "--quiet", "--sound-driver", "jack", *other]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("midi-dancer: error: --sound-driver is for the built-in synth: not with --midi-out "
                           "or --no-music"), err


@pytest.mark.parametrize("option", [["--sound-driver", "jack"], ["--soundfont", "x.sf2"]])
def test_live_sound_options_without_sound_are_one_line(capsys, option):
    assert main(["live", "--sim", "--from-file", *option]) == 2
    assert capsys.readouterr().err.strip() == "midi-dancer: error: --sound-driver and --soundfont need --sound"
