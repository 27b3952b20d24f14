"""The desk cannot hurt the show (issue "The robot is safe on every path", item 9): signed cues that a
sniffer cannot reuse, every cue behind one error boundary, junk rate-limited in the log, a song loaded
off the control loop (cancellable, Ctrl-C at once), `midi-dancer cue`."""

from __future__ import annotations

import json
import random
import socket
import string
import subprocess
import sys
import time

import pytest
from midi_dancer.errors import MidiDancerError
from midi_dancer.robot.cli import main
from midi_dancer.robot.show.cues import MAX_SKEW_S, sign
from midi_dancer.robot.show.desk_osc import COMMANDS, LOG_BURST, PREFIX, REPLY_ADDRESS, StageControl, encode
from pythonosc.osc_packet import OscPacket

from tests.helpers import SCALE, conductor, make_midi, note_track
from tests.test_stage import FakeStage, reply

TOKEN = "s3cret"


class Clock:
    def __init__(self, t: float = 1.8e9) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def signed_control(stage, plain: bool = False, log=None, clock=None) -> StageControl:
    control = StageControl(stage, TOKEN, log=(log.append if log is not None else lambda line: None),
                           plain_token=plain)
    if clock is not None:
        control.verifier.now = clock
    return control


def signed(control: StageControl, address: str, *args, now=None) -> tuple[str, list]:
    return reply(control, address, *sign(TOKEN, address, list(args), **({"now": now} if now else {})))


# Signed cues ----------------------------------------------------------------------------------------------
def test_a_signed_cue_is_taken_once_and_a_sniffed_one_never():
    stage, clock = FakeStage(), Clock()
    control = signed_control(stage, clock=clock)
    packet = encode("/midi-dancer/start", sign(TOKEN, "/midi-dancer/start", [5], now=clock))
    assert control.handle(packet)[0][1][1] == "ok" and stage.calls == [("start", 5)]
    assert "replayed" in control.handle(packet)[0][1][2]  # the same packet again: refused
    clock.t += 0.001
    later = sign(TOKEN, "/midi-dancer/start", [5], now=clock)
    changed = encode("/midi-dancer/start", [later[0], 9])  # the bar changed under its signature
    assert "wrong signature" in control.handle(changed)[0][1][2]
    moved = encode("/midi-dancer/stop", later[:1])  # its signature on another address
    assert "wrong signature" in control.handle(moved)[0][1][2]
    assert stage.calls == [("start", 5)]


def test_a_stale_cue_and_a_plain_token_on_the_network_are_refused():
    stage, clock = FakeStage(), Clock()
    control = signed_control(stage, clock=clock)
    old = Clock(clock.t - MAX_SKEW_S - 1)
    assert "stale cue" in signed(control, "/midi-dancer/stop", now=old)[1][2]
    assert "must be signed" in reply(control, "/midi-dancer/stop", TOKEN)[1][2]  # in clear: a sniffer could reuse it
    other = encode("/midi-dancer/stop", sign("not-the-token", "/midi-dancer/stop", [], now=clock))
    assert "wrong signature" in control.handle(other)[0][1][2]
    assert stage.calls == []
    loopback = signed_control(FakeStage(), plain=True, clock=clock)
    assert reply(loopback, "/midi-dancer/stop", TOKEN)[1][1] == "ok"  # on loopback the bare token still works
    assert signed(loopback, "/midi-dancer/stop", now=clock)[1][1] == "ok"


# One error boundary, random cues ----------------------------------------------------------------------
class BrittleStage(FakeStage):
    """A stage whose methods fail in every way a real one can: a user error, the file system, a bug."""

    def __init__(self, rng: random.Random) -> None:
        super().__init__()
        self.rng = rng

    def _maybe_fail(self) -> None:
        kind = self.rng.randrange(4)
        if kind == 1:
            raise MidiDancerError("no such song")
        if kind == 2:
            raise OSError(36, "File name too long", "x" * 500)
        if kind == 3:
            raise RuntimeError("a bug")

    def load(self, song):
        self._maybe_fail()
        return super().load(song)

    def style(self, name):
        self._maybe_fail()
        return super().style(name)

    def start(self, bar):
        self._maybe_fail()
        return super().start(bar)


def random_argument(rng: random.Random):
    kind = rng.randrange(5)
    if kind == 0:
        return rng.randrange(-2**31, 2**31)
    if kind == 1:
        return rng.random() * 1e6
    if kind == 2:
        return "".join(rng.choice(string.printable) for _ in range(rng.choice((0, 1, 50, 500, 5000))))
    if kind == 3:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
    return rng.choice((True, False))


@pytest.mark.parametrize("authenticated", [True, False])
def test_every_address_with_random_arguments_gets_a_reply_and_never_ends_the_stage(authenticated):
    rng, clock, log = random.Random(29), Clock(), []
    control = signed_control(BrittleStage(rng), log=log, clock=clock)
    for _ in range(2000):
        address = PREFIX + rng.choice(list(COMMANDS))
        args = [random_argument(rng) for _ in range(rng.randrange(4))]
        clock.t += 0.001
        packet = encode(address, sign(TOKEN, address, args, now=clock) if authenticated else args)
        replies = control.handle(packet)
        assert len(replies) == 1
        address, values = replies[0]
        assert address in (REPLY_ADDRESS, PREFIX + "status") and len(encode(address, values)) < 70_000
    assert len(log) <= 2000  # (and far fewer: junk is rate-limited)


def test_a_flood_of_junk_is_rate_limited_in_the_log():
    # Before: every junk packet wrote a log line (38.7k lines, 1.78 MB in 10 s).
    clock, log = Clock(0.0), []
    control = StageControl(FakeStage(), TOKEN, log=log.append, now=clock)
    for n in range(10_000):
        clock.t = n * 0.001  # 10 s of 1000 bad packets a second
        control.handle(b"junk")
    clock.t = 10.5
    control.handle(b"junk")
    assert LOG_BURST <= len(log) <= 2 * LOG_BURST + 2
    assert any("more error(s)" in line for line in log)


# The stage command ----------------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def stage_process(tmp_path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "stage", "--sim", "--no-music",
                             "--rig", "arm-torso-4", "--osc-port", str(port), "--osc-token", TOKEN, "--for", "120"],
                            stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()
    assert "listening for OSC" in line, line
    yield proc, port
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def cue(port: int, command: str, *args, timeout: float = 10.0) -> list:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as desk:
        desk.settimeout(timeout)
        address = PREFIX + command
        desk.sendto(encode(address, sign(TOKEN, address, list(args))), ("127.0.0.1", port))
        return list(next(iter(OscPacket(desk.recvfrom(65536)[0]).messages)).message.params)


@pytest.mark.realtime
def test_a_long_load_is_off_the_control_loop_and_a_stop_cancels_it(tmp_path, stage_process):
    # Before: /load ran on the control loop: a 4-hour song blocked /status for over 10 minutes and
    # deferred Ctrl-C 218 s.
    proc, port = stage_process
    song = tmp_path / "long.mid"
    notes = [(60 + (k * 7) % 24, k * 0.25, 0.25) for k in range(40_000)]  # ~80 minutes at 120 bpm
    make_midi(conductor(), note_track(notes)).save(song)
    assert cue(port, "load", str(song))[1] == "ok"
    began = time.monotonic()
    status = json.loads(cue(port, "status")[0])
    assert status["state"] == "loading" and time.monotonic() - began < 2.0
    assert "still loading" in cue(port, "start", 1)[2]
    assert "cancelled" in cue(port, "stop")[2]
    assert json.loads(cue(port, "status")[0])["state"] == "idle"
    began = time.monotonic()
    proc.send_signal(2)
    assert proc.wait(timeout=30) == 0 and time.monotonic() - began < 5.0


@pytest.mark.realtime
def test_a_bad_cue_never_ends_the_stage_and_midi_dancer_cue_drives_it(tmp_path, stage_process, capsys):
    proc, port = stage_process
    assert cue(port, "style", "x" * 500)[1] == "error"  # before: "File name too long" ended the stage
    assert cue(port, "load", str(tmp_path))[1] in ("ok", "error")  # a folder: refused now or when it loads
    song = tmp_path / "song.mid"
    make_midi(conductor(), note_track([(p, o + 8 * k, n) for k in range(2) for p, o, n in SCALE])).save(song)
    argv = ["cue", "--port", str(port), "--token", TOKEN]
    assert main([*argv, "load", str(song)]) == 0
    deadline = time.monotonic() + 60
    while json.loads(cue(port, "status")[0])["state"] == "loading":
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert main([*argv, "status"]) == 0
    assert json.loads(capsys.readouterr().out.split("\n", 1)[1])["song"] == str(song)
    assert main([*argv, "start", "nine"]) == 2  # not a bar: refused before sending
    assert main(["cue", "--port", str(port), "--token", "wrong", "stop"]) == 2
    assert "wrong signature" in capsys.readouterr().out
    assert proc.poll() is None
    proc.send_signal(2)
    assert proc.wait(timeout=30) == 0


def test_a_stage_open_to_the_network_needs_a_token(capsys):
    assert main(["stage", "--sim", "--no-music", "--osc-host", "0.0.0.0", "--for", "1"]) == 2
    assert "open to the network: give a token" in capsys.readouterr().err


def test_cue_without_a_stage_says_so(capsys, monkeypatch):
    monkeypatch.setattr("midi_dancer.robot.cli.cue.REPLY_TIMEOUT_S", 0.3)
    assert main(["cue", "--port", str(free_port()), "--token", TOKEN, "status"]) == 4
    assert "no reply from 127.0.0.1" in capsys.readouterr().err


# ---- the desk's state machine, in process (robot/show/desk.py) ---------------------------------------------
class RecordingPort:
    """A MIDI output that keeps what it is sent (mido's port interface: send, reset, close)."""

    def __init__(self) -> None:
        self.sent: list = []

    def send(self, message) -> None:
        self.sent.append(message)

    def reset(self) -> None:
        pass

    def close(self) -> None:
        pass


def wait_for(condition, within_s: float) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.05)


@pytest.mark.parametrize("music", [True, False], ids=["with music", "silent"])
def test_the_desk_loads_changes_style_starts_at_a_bar_and_stops_on_a_simulated_bus(tmp_path, music):
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.show.desk import DESK_STOPPED, StageShow
    from midi_dancer.robot.show.request import ShowRequest

    from tests.helpers import SCALE, conductor, make_midi, note_track

    song = tmp_path / "song.mid"  # 4 bars of the scale (2 s a bar at 120 BPM)
    make_midi(conductor(), note_track([(p, o + 8 * k, n) for k in range(2) for p, o, n in SCALE])).save(song)
    port, lines = (RecordingPort() if music else None), []
    desk = StageShow(ShowRequest(sim=True), [load_rig("arm-torso-4")], port, None, "default", log=lines.append)
    with pytest.raises(MidiDancerError, match="no song loaded"):
        desk.start(1)
    assert desk.load(str(song)).startswith("loading")
    wait_for(lambda: not desk.loading, 60)
    desk.report_loading()
    assert f"stage: loaded {song}: 8.0 s, 4 bars" in lines and any("feasibility: " in line for line in lines)
    assert desk.style("calm") == "style calm" and desk.status()["style"] == "calm"
    with pytest.raises(MidiDancerError, match="bars 1–4"):
        desk.start(5)
    assert desk.start(3) == f"starting {song} at bar 3"
    assert desk.status()["state"] == "performing" and desk.status()["started_at_bar"] == 3
    with pytest.raises(MidiDancerError, match="while a song is performing"):
        desk.load(str(song))
    if music:  # the last two bars, to their end
        wait_for(lambda: not desk.performing, 60)
        assert desk.status()["last"][0]["ended"] == "end of song"
        notes = [m for m in port.sent if m.type == "note_on" and m.velocity]
        assert [m.note for m in notes] == [p for p, _, _ in SCALE], [m.note for m in notes]  # bars 3–4: once
    else:
        time.sleep(3.0)  # the simulator's start and (on a quiet machine) the start ramp
        assert desk.stop() == "stopping: ramping to rest"
        wait_for(lambda: not desk.performing, 30)
        assert desk.status()["last"][0]["ended"].startswith(DESK_STOPPED)  # (… "during the start ramp" when busy)
    assert desk.status()["state"] == "idle" and desk.failure is None
