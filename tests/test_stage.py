"""A show with several robots and a DAW: several rigs in one process, the Link timeline, OSC stage control
(robot/timing, robot/show/ensemble.py, `perform --rig A --rig B`, `perform --link`, `midi-dancer stage`, docs/show.md)."""

from __future__ import annotations

import contextlib
import json
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.music import song_from_midi
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig.trajectory import interpolate_frame
from midi_dancer.robot.show.desk_osc import REPLY_ADDRESS, STATUS_ADDRESS, StageControl, encode
from midi_dancer.robot.timing.link import LinkState
from midi_dancer.robot.timing.timeline import (
    LINK_STOPPED,
    LinkTimeline,
    SharedStart,
    SongBeats,
    TimelineClock,
)
from pythonosc.osc_packet import OscPacket

from tests.helpers import SCALE, conductor, make_midi, note_track
from tests.link_show import in_private_network, private_network_unavailable

RIG_B_NAME = "second-robot"


# ---- the timelines ----------------------------------------------------------------------------------------
class FakeSession:
    """A Link session on a fake clock: beat = (t − origin) · tempo / 60, tempo changes keep the beat."""

    def __init__(self, bpm: float = 120.0) -> None:
        self.now, self.origin, self.bpm, self.playing, self.quantum = 100.0, 99.0, bpm, False, 4.0

    def state(self) -> LinkState:
        return LinkState(self.now, (self.now - self.origin) * self.bpm / 60.0, self.bpm, self.playing, 1,
                         self.quantum)

    def set_quantum(self, quantum: float) -> None:
        self.quantum = quantum

    def set_tempo(self, bpm: float) -> None:
        beat = self.state().beat
        self.bpm = bpm
        self.origin = self.now - beat * 60.0 / bpm


def song(bpm: float = 120.0, numerator: int = 4):
    return song_from_midi(make_midi(conductor(((0, bpm),), ((0, numerator, 4),)), note_track(SCALE * 2)))


def test_a_link_song_starts_on_the_bar_the_transport_started_and_stretches_with_the_session_tempo():
    session = FakeSession(120.0)
    timeline = LinkTimeline(session, SongBeats.of(song(120.0)), rigs=2)
    timeline.ready(session.now)
    assert timeline.song_time(session.now) is None  # one rig is not ready yet
    timeline.ready(session.now)
    session.now = 103.05  # beat 8.1: the transport has not started
    assert timeline.song_time(session.now) is None
    session.playing = True  # seen 50 ms after the bar line at beat 8 (t = 103.0)
    assert timeline.song_time(session.now) == pytest.approx(0.05)
    assert timeline.start_beat == 8.0
    assert timeline.wall_time(2.0) == pytest.approx(105.0)  # 4 quarter notes at 120 BPM
    session.now = 105.0
    session.set_tempo(90.0)  # from beat 12 on, a beat lasts 2/3 s
    assert timeline.wall_time(4.0) == pytest.approx(105.0 + 4 * 60 / 90)
    assert timeline.song_time(105.0 + 60 / 90) == pytest.approx(2.5)
    assert timeline.ended_by() is None
    session.playing = False  # the DAW stops its transport: the show ends
    timeline.state()
    assert timeline.ended_by() == LINK_STOPPED


def test_a_transport_seen_late_or_start_on_bar_waits_for_the_next_bar_line():
    session = FakeSession(120.0)
    session.playing = True
    session.now = 103.5  # beat 9: half a second after the bar line
    late = LinkTimeline(session, SongBeats.of(song()), rigs=1)
    late.ready(session.now)
    late.state()
    assert late.start_beat == 12.0
    no_transport = LinkTimeline(session, SongBeats.of(song(numerator=3)), rigs=1, wait_for_play=False)
    no_transport.ready(session.now)
    no_transport.state()
    assert no_transport.start_beat == 12.0 and session.quantum == 3.0  # the song's bar: 3 quarter notes


def test_a_start_at_a_bar_puts_that_bar_on_the_sessions_bar_line():
    beats = SongBeats.of(song(120.0), from_s=4.0)  # bar 3 of a 4/4 song at 120 BPM
    assert beats.first_bar_quarter == pytest.approx(8.0)
    shared = SharedStart(2, from_s=4.0)
    shared.ready(10.0)
    assert shared.song_time(10.0) is None
    shared.ready(11.0)
    assert shared.wall_time(4.0) == pytest.approx(11.15) and shared.song_time(12.15) == pytest.approx(5.0)


def test_the_music_clock_waits_on_the_timeline_and_frames_interpolate_per_joint():
    shared = SharedStart(1)
    shared.ready(time.monotonic() - 0.15)  # the song started now
    clock = TimelineClock(shared, lead_s=0.0)
    began = time.monotonic()
    clock.wait_until(0.05)
    assert 0.04 <= time.monotonic() - began <= 0.2
    times = np.arange(4) * 0.1
    frames = np.array([[0, 100], [10, 200], [20, 300], [30, 400]])
    assert interpolate_frame(times, frames, 0.05).tolist() == [5, 150]
    assert interpolate_frame(times, frames, np.array([0.0, 0.25])).tolist() == [0, 350]
    assert interpolate_frame(times, frames, 5.0).tolist() == [30, 400]


# ---- several rigs in one process ------------------------------------------------------------------------
def second_rig(tmp_path: Path, port: str | None = None) -> Path:
    """A copy of the default 4-joint rig under another name (and `port`)."""
    from midi_dancer.robot.rig import CALIBRATION_DIR

    text = (CALIBRATION_DIR / "arm-torso-4.toml").read_text()
    lines = text.splitlines()
    name_line = next(i for i, line in enumerate(lines) if line.startswith("name ="))
    lines[name_line] = f'name = "{RIG_B_NAME}"'
    if port is not None:
        lines = [f'port = "{port}"' if line.startswith("port =") else line for line in lines]
    path = tmp_path / "second.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def perform_two(tmp_path: Path, *extra: str) -> tuple[int, dict]:
    song_path = tmp_path / "song.mid"
    make_midi(conductor(), note_track(SCALE)).save(song_path)
    report = tmp_path / "two.json"
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "perform", str(song_path), "--sim",
                          "--quiet", "--no-music", "--rig", "arm-torso-4", "--rig", str(second_rig(tmp_path)),
                          "--report", str(report), *extra], capture_output=True, text=True, timeout=180)
    return run.returncode, json.loads(report.read_text()) | {"stderr": run.stderr}


@pytest.mark.realtime
def test_two_rigs_in_one_process_start_together_each_on_its_own_bus(tmp_path):
    code, report = perform_two(tmp_path, "--style", "default", "--style", "paper-a")
    assert code == 0, report["stderr"]
    first, second = report["rigs"]
    assert [first["rig"], second["rig"]] == ["arm-torso-4", RIG_B_NAME]
    assert first["ended"] == second["ended"] == "end of song"
    assert first["performance_start"] == second["performance_start"]  # one start for both
    assert first["frames"] > 100 and abs(first["frames"] - second["frames"]) <= 1
    assert first["simulated"]["arrival"]["error_median_ms"] < 30
    pytest.importorskip("matplotlib")
    picture = tmp_path / "second.png"
    assert main(["report", str(tmp_path / "two.json"), "-o", str(picture), "--rig", RIG_B_NAME]) == 0
    assert picture.stat().st_size > 0
    assert main(["report", str(tmp_path / "two.json"), "-o", str(picture), "--rig", "nobody"]) == 2


@pytest.mark.realtime
def test_one_rig_stopping_safely_stops_the_show(tmp_path):
    code, report = perform_two(tmp_path, "--faults", "silent=1@2.5")  # one servo stops answering mid-song
    assert code == 3, report["stderr"]
    assert report["exit_code"] == 3
    ended = {r["rig"]: r["ended"] for r in report["rigs"]}
    assert any(text.startswith("safety stop") for text in ended.values())
    assert f"stopped because {RIG_B_NAME} stopped" in ended.values() or "stopped because arm-torso-4 stopped" in \
        ended.values()  # the other ramped to rest, and says why
    assert all(r["duration_s"] < 6.0 for r in report["rigs"])


def test_two_rigs_on_one_port_are_refused_before_anything_moves(tmp_path, capsys):
    second = second_rig(tmp_path, port="/dev/ttyUSB7")
    first = tmp_path / "first.toml"
    first.write_text(second.read_text().replace(f'name = "{RIG_B_NAME}"', 'name = "first"'))
    assert main(["perform", "--rig", str(first), "--rig", str(second), "--no-music"]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "both on /dev/ttyUSB7" in line and "one bus per rig" in line
    assert main(["perform", "--rig", "arm-torso-4", "--rig", "arm-torso-4", "--sim"]) == 2
    assert main(["perform", "--rig", "arm-torso-4", "--rig", str(second), "--port", "/dev/x"]) == 2
    assert main(["perform", "--rig", "arm-torso-4", "--rig", str(second), "--style", "a", "--style", "b",
                 "--style", "c", "--sim"]) == 2
    assert main(["perform", "--link-start", "bar", "--sim"]) == 2
    assert main(["perform", "--link", "--stream", "profiled", "--sim"]) == 2
    assert main(["stage", "--sim", "--record", str(tmp_path / "x.npz")]) == 2  # nothing a stage would keep


# ---- OSC --------------------------------------------------------------------------------------------------
class FakeStage:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def load(self, song: str) -> str:
        if song == "missing.mid":
            raise MidiDancerError("missing.mid: no such file")
        self.calls.append(("load", song))
        return "loaded"

    def style(self, name: str) -> str:
        self.calls.append(("style", name))
        return "style"

    def start(self, bar: int) -> str:
        self.calls.append(("start", bar))
        return "starting"

    def stop(self) -> str:
        self.calls.append(("stop",))
        return "stopping"

    def status(self) -> dict:
        return {"state": "idle"}


def reply(control: StageControl, address: str, *args) -> tuple[str, list]:
    (out,) = control.handle(encode(address, list(args)))
    return out


def test_every_osc_command_with_the_token_and_none_without_it():
    stage, log = FakeStage(), []
    control = StageControl(stage, token="s3cret", log=log.append)
    assert reply(control, "/midi-dancer/load", "s3cret", "song.mid") == (REPLY_ADDRESS, ["load", "ok", "loaded"])
    assert reply(control, "/midi-dancer/style", "s3cret", "paper-a")[1][1] == "ok"
    assert reply(control, "/midi-dancer/start", "s3cret", 5)[1][1] == "ok"
    assert reply(control, "/midi-dancer/start", "s3cret")[1][1] == "ok"  # the bar may be left out: bar 1
    assert reply(control, "/midi-dancer/stop", "s3cret")[1][1] == "ok"
    address, args = reply(control, "/midi-dancer/status", "s3cret")
    assert address == STATUS_ADDRESS and json.loads(args[0]) == {"state": "idle"}
    assert stage.calls == [("load", "song.mid"), ("style", "paper-a"), ("start", 5), ("start", 1), ("stop",)]
    refused = [reply(control, "/midi-dancer/start", "wrong", 1), reply(control, "/midi-dancer/stop"),
               reply(control, "/midi-dancer/start", "s3cret", "5"), reply(control, "/midi-dancer/start", "s3cret", 1, 2),
               reply(control, "/midi-dancer/start", "s3cret", 1.5), reply(control, "/midi-dancer/dance", "s3cret"),
               reply(control, "/other/start", "s3cret"), reply(control, "/midi-dancer/load", "s3cret", "missing.mid")]
    assert all(address == REPLY_ADDRESS and args[1] == "error" for address, args in refused)
    assert refused[0][1][2] == "wrong or missing token" and "no such file" in refused[-1][1][2]
    assert len(stage.calls) == 5  # nothing more happened
    assert sum("error" in line for line in log) == len(refused)  # each refusal is logged


def test_a_thousand_malformed_packets_change_nothing_and_each_gets_an_error_reply():
    stage = FakeStage()
    control = StageControl(stage, token="s3cret")
    rng = random.Random(19)
    valid = [encode("/midi-dancer/start", ["s3cret", 3]), encode("/midi-dancer/load", ["s3cret", "a.mid"]),
             encode("/midi-dancer/stop", ["s3cret"])]
    for n in range(1000):
        kind = n % 4
        if kind == 0:  # noise
            packet = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 64)))
        elif kind == 1:  # a valid packet cut short
            source = rng.choice(valid)
            packet = source[: rng.randrange(1, len(source))]
        elif kind == 2:  # our address, a broken type tag or arguments
            packet = b"/midi-dancer/start\x00\x00" + b"," + bytes(rng.randrange(256) for _ in range(rng.randrange(40)))
        else:  # a bundle with garbage inside
            packet = b"#bundle\x00" + bytes(rng.randrange(256) for _ in range(rng.randrange(8, 48)))
        replies = control.handle(packet)
        assert replies and all(address == REPLY_ADDRESS and args[1] == "error" for address, args in replies)
    assert stage.calls == []


@contextlib.contextmanager
def stage_on_loopback(*options: str):
    """`midi-dancer stage --rig arm-torso-4 --osc-token t0k OPTIONS` on a free loopback port, as the README
    shows it (its music too, unless OPTIONS hush it): yields (the process, cue(address, *args) → reply)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    stage = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "stage", "--rig", "arm-torso-4",
                              "--osc-port", str(port), "--osc-token", "t0k", "--for", "120", *options],
                             stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while not (line := stage.stderr.readline()).startswith("stage: listening"):
            assert line, "".join(lines)
            lines.append(line)
        assert f"listening for OSC on 127.0.0.1:{port}" in line, line
        assert not any("Traceback" in line or "error" in line for line in lines), lines
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as desk:
            desk.settimeout(60)

            def cue(address: str, *args) -> list:
                desk.sendto(encode(address, ["t0k", *args]), ("127.0.0.1", port))
                message = next(iter(OscPacket(desk.recvfrom(65536)[0]).messages)).message
                return message.params

            yield stage, cue
        stage.send_signal(2)  # Ctrl-C ends the stage
        assert stage.wait(timeout=30) == 0
    finally:
        if stage.poll() is None:
            stage.kill()


def load_and_start(cue, song_path: Path, bar: int) -> None:
    assert cue("/midi-dancer/load", str(song_path))[1] == "ok"  # (it loads on a thread of its own)
    deadline = time.monotonic() + 60
    while json.loads(cue("/midi-dancer/status")[0])["state"] == "loading":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert cue("/midi-dancer/start", bar)[1] == "ok"
    assert json.loads(cue("/midi-dancer/status")[0])["state"] == "performing"


def wait_idle(cue, within_s: float) -> dict:
    deadline = time.monotonic() + within_s
    while (status := json.loads(cue("/midi-dancer/status")[0]))["state"] != "idle":
        assert time.monotonic() < deadline
        time.sleep(0.2)
    return status


@pytest.mark.realtime
def test_the_stage_command_takes_cues_over_osc_on_loopback(tmp_path):
    song_path = tmp_path / "song.mid"
    make_midi(conductor(), note_track([(p, o + 8 * k, n) for k in range(4) for p, o, n in SCALE])).save(song_path)
    with stage_on_loopback("--sim") as (_stage, cue):  # with its music (here: no sound card, one line)
        assert cue("/midi-dancer/start")[1] == "error"  # no song yet
        load_and_start(cue, song_path, 2)
        time.sleep(5.0)  # the simulator's start and the start ramp: then the song
        assert cue("/midi-dancer/stop")[1] == "ok"
        status = wait_idle(cue, 30)
        assert status["last"][0]["ended"] == "stopped by the desk (/midi-dancer/stop)"
        assert status["started_at_bar"] == 2


@pytest.mark.realtime
def test_the_stage_plays_the_song_on_the_built_in_synth(jack_sound_card, tmp_path):
    from tests.test_synth import JackRecorder, synth_or_skip

    synth_or_skip("jack").close()
    song_path = tmp_path / "song.mid"
    make_midi(conductor(), note_track(SCALE)).save(song_path)
    recorder = JackRecorder("midi-dancer:left", seconds=40.0, wait_s=30.0)
    try:
        with stage_on_loopback("--sim", "--sound-driver", "jack") as (_stage, cue):
            load_and_start(cue, song_path, 1)
            assert wait_idle(cue, 60)["last"][0]["ended"] == "end of song"
    finally:
        recorder.close()
    level = np.abs(recorder.samples)
    assert level.max() > 0.01 and (level > 0.01).sum() > recorder.rate  # over a second of sound: the song


# ---- Ableton Link, inside a private network namespace ---------------------------------------------------------
def require_private_network() -> None:
    """Skip (with the reason) where a private network namespace or aalink is not to be had: Link is never
    tested on the machine's real network."""
    why = private_network_unavailable()
    if why:
        pytest.skip(f"Link tests run only inside a private network namespace: {why}")
    pytest.importorskip("aalink")


@pytest.mark.realtime
def test_two_robots_and_a_daw_on_a_link_session_land_on_the_same_beat_and_follow_its_tempo(tmp_path):
    require_private_network()
    rig_b = second_rig(tmp_path)
    run = subprocess.run(in_private_network([sys.executable, "-m", "tests.link_show", str(tmp_path / "show"),
                                             "--rig", "arm-torso-4", "--rig", str(rig_b), "--tempo", "60",
                                             "--change-to", "45", "--change-after", "3", "--stop-after", "2"]),
                         capture_output=True, text=True, timeout=300, cwd=Path(__file__).resolve().parent.parent)
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    for robot in result["robots"]:
        assert robot["ended"] == LINK_STOPPED and robot["exit_code"] == 0
        assert robot["tempo_bpm"] == [60.0, 45.0]
    offset = result["robot2_offset_ms"]
    # The same beat: most beats within a frame (10 ms) of each other, none more than five frames apart. The
    # precision itself (goal p95 <= 5 ms, measured 1-3 ms beside 4 busy loops: bench/realtime.py) is the
    # benches' to measure; a CI machine once put 2 of 11 beats 21-40 ms apart with nothing else wrong. Further
    # apart is allowed only where a robot's own report says the machine held it back (a late or dropped
    # frame, its simulator starved).
    held_back = [robot for robot in result["robots"]
                 if robot["overruns"] or robot["dropped_frames"] or robot["sim_stall_max_ms"] >= 10.0]
    assert offset["beats"] >= 5 and abs(offset["median"]) <= 5.0, offset
    assert ((offset["within_frame"] >= 0.75 and offset["max_abs"] <= 50.0)
            or (held_back and offset["p95_abs"] <= 50.0)), (offset, result["robots"])
    change = result["tempo_change"]
    assert change["first_bar_after"]["beats"] + change["after_first_bar"]["beats"] >= 2, change
    for phase in ("first_bar_after", "after_first_bar"):
        if change[phase]["beats"]:
            assert abs(change[phase]["late_median_ms"]) <= 30.0, change


def test_live_takes_the_link_sessions_beat_in_its_own_seconds():
    from midi_dancer.robot.live.beats import LinkBeats, LiveBeats

    session = FakeSession(100.0)  # beat 0 at monotonic 99.0
    beats = LiveBeats(link=LinkBeats(session))
    beats.link.origin_monotonic_s = 98.0  # the live session began a second before
    beat_map = beats.beat_map()
    assert beat_map.source == "link" and beat_map.bpm == pytest.approx(100.0)
    assert beat_map.origin_s == pytest.approx(1.0) and beat_map.beat_at(1.6) == pytest.approx(1.0)


@pytest.mark.realtime
def test_live_and_the_link_command_meet_in_a_private_network(tmp_path):
    require_private_network()
    cli = f"{sys.executable} -m midi_dancer.robot.cli"
    report = tmp_path / "live.json"
    # (a newcomer's own tempo once took sessions over: robot/timing/link.py ENABLE_DELAY_S, docs/show.md)
    script = (f"{cli} link --tempo 100 --for 120 > {tmp_path / 'link.out'} & conductor=$!; sleep 1.5; "
              f"{cli} link --for 1.5 > {tmp_path / 'peer.out'}; "
              f"{cli} live --sim --from-file --link --duration 4 --quiet --report {report}; "
              f"rc=$?; kill $conductor; wait; exit $rc")
    run = subprocess.run(in_private_network(["sh", "-c", script]), capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-1500:]
    result = json.loads(report.read_text())
    assert result["beat_source"] == "link" and result["bpm"] == pytest.approx(100.0, abs=0.01)
    assert "link: joined, 1 other peer(s), 100.0 BPM" in run.stderr
    assert "1 peer(s), 100.00 BPM" in (tmp_path / "peer.out").read_text()  # `link` shows the session


def test_the_music_plays_on_the_timeline_early_by_its_latency():
    import mido
    from midi_dancer.robot.midi.player import MidiPlayer

    class Port:
        latency_s = 0.03
        sent: list = []

        def send(self, message) -> None:
            self.sent.append((time.monotonic(), message.note))

    shared = SharedStart(1)
    shared.ready(time.monotonic() - 0.1)  # song time 0 comes in 50 ms
    schedule = [(0.0, mido.Message("note_on", note=60)), (0.2, mido.Message("note_on", note=62))]
    player = MidiPlayer(Port(), schedule, None)
    player.clock = TimelineClock(shared, lead_s=player.latency_s)
    player.start()
    player._thread.join(timeout=5)
    (t0, first), (t1, second) = Port.sent
    assert (first, second) == (60, 62)
    assert t0 == pytest.approx(shared.wall_time(0.0) - 0.03, abs=0.008)
    assert t1 == pytest.approx(shared.wall_time(0.2) - 0.03, abs=0.008)


def test_the_collector_stays_frozen_until_the_last_of_several_shows_ends():
    import gc

    from midi_dancer.robot.deadlines import collector_kept_short

    first, second = collector_kept_short(), collector_kept_short()
    first.__enter__()
    second.__enter__()
    first.__exit__(None, None, None)  # one rig's show ended: the other's is still on
    assert gc.get_freeze_count() > 0
    second.__exit__(None, None, None)
    assert gc.get_freeze_count() == 0
