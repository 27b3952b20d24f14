"""Performing end to end over the pty, with faults, signals and MIDI output."""

import gc
import json
import os
import signal
import subprocess
import sys
import time

import mido
import numpy as np
import pytest
from dynamixel_sdk import PacketHandler
from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.robot.bus.driver import BusError, DynamixelBus, SafetyError
from midi_dancer.robot.deadlines import DeadlineClock
from midi_dancer.robot.dynamixel import protocol as p
from midi_dancer.robot.dynamixel.control_table import GOAL_POSITION, PRESENT_POSITION
from midi_dancer.robot.midi.player import MidiPlayer
from midi_dancer.robot.midi.schedule import midi_schedule
from midi_dancer.robot.perform import PerformanceStopped, PerformOptions, perform
from midi_dancer.robot.perform.analysis import fidelity_deg, true_angles
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.rig.retarget import retarget
from midi_dancer.robot.sim import PtyServer, Recorder, SimProcess, parse_faults, simulated_bus

from tests.helpers import PolledJackInput, conductor, make_midi, note_events, note_track

pytestmark = [pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS"), pytest.mark.realtime]

RIG = load_rig("arm-torso-4")


def short_midi(seconds: int = 3) -> mido.MidiFile:
    beats = 2 * seconds  # 120 bpm
    melody = note_track([(67 + (k % 5) * 2, k * 0.5, 0.5) for k in range(2 * beats)], name="Lead", program=73)
    drums = note_track([(36 if k % 2 == 0 else 38, k, 0.1) for k in range(beats)], channel=9)
    return make_midi(conductor(), melody, drums)


def setup(midi=None, faults=None, rig=RIG):
    plan = plan_motion(melody_of(song_from_midi(midi or short_midi(), "short.mid")))
    trajectory, _ = retarget(plan, rig)
    recorder = Recorder()
    server = PtyServer(simulated_bus(rig, faults=parse_faults(faults), recorder=recorder)).start()
    try:
        bus = DynamixelBus.open(rig, port_name=server.path)
    except BaseException:
        server.stop()  # (a failed open must not leave its simulator serving into the next test)
        raise
    keys = plan.key_times_s
    return plan, trajectory, recorder, server, bus, keys


def written_goals(recorder) -> dict[int, list[int]]:
    """Every Goal Position the controller sent, by servo ID (decoded from the simulator's log)."""
    return recorded_goals([raw[1] for raw in recorder.instructions])


def recorded_goals(instructions_hex) -> dict[int, list[int]]:
    """Every Goal Position in a list of recorded instruction packets (hex), by servo ID."""
    goals: dict[int, list[int]] = {}
    parser = p.PacketParser()
    for raw in instructions_hex:
        for packet in parser.feed(bytes.fromhex(str(raw)), 0.0):
            params = packet.params
            if packet.instruction == p.SYNC_WRITE:
                address, size = params[0] | params[1] << 8, params[2] | params[3] << 8
                if address <= GOAL_POSITION < address + size:
                    at = GOAL_POSITION - address
                    for k in range(4, len(params), size + 1):
                        goals.setdefault(params[k], []).append(int.from_bytes(params[k + 1 + at : k + 5 + at], "little"))
    return goals


def check_never_outside_limits(recorder, rig) -> None:
    goals = written_goals(recorder)
    assert goals
    for joint in rig.joints:
        low, high = joint.tick_limits()
        values = goals.get(joint.servo_id, [])
        assert values and min(values) >= low and max(values) <= high, joint.name


@pytest.mark.parametrize("streaming", ["dense", "profiled"])
def test_a_short_song_performs_and_the_servos_follow_the_plan(streaming):
    # The simulator in a process of its own, as `perform --sim` runs it: a simulator thread in the test's
    # process competed with the controller for the interpreter lock, and under load the shafts lagged.
    plan = plan_motion(melody_of(song_from_midi(short_midi(), "short.mid")))
    trajectory, _ = retarget(plan, RIG)
    keys = plan.key_times_s
    with SimProcess(RIG, record=True) as server:
        bus = DynamixelBus.open(RIG, port_name=server.path)
        try:
            report = perform(bus, trajectory, keys, PerformOptions(streaming=streaming))
        finally:
            bus.close()
    assert report.ended == "end of song" and report.comm_errors == 0
    recording = server.recording
    goals = recorded_goals(recording["instr_raw"])
    for joint in RIG.joints:
        low, high = joint.tick_limits()
        assert min(goals[joint.servo_id]) >= low and max(goals[joint.servo_id]) <= high, joint.name
    t, angles, names = true_angles(RIG, recording, report.performance_start - server.started_at)
    late = t >= 0.2
    fidelity = fidelity_deg(trajectory, t[late], angles[late], names)
    for name, rms_deg in fidelity.items():
        assert rms_deg < (8.0 if streaming == "profiled" else 3.0), (name, rms_deg)
    # Torque off at the end, everywhere (read back by the performer before it returned).
    assert not recording["torque"][-1].any()


def test_a_full_garbage_collection_mid_show_leaves_the_objects_made_before_it_alone():
    # A full collection stops every thread while it scans every object: 100–300 ms in a big process
    # (a test run, MuJoCo loaded), longer than the 200 ms Bus Watchdog — CI saw it trip mid-song with the
    # controller "silent". The show freezes what existed before it; what it makes itself is collected.
    plan, trajectory, recorder, server, bus, keys = setup()
    made_before = [[k] for k in range(200_000)]
    frozen_mid_show = []

    def collect_mid_show(t, report):
        if not frozen_mid_show and t > 1.0:
            frozen_mid_show.append(gc.get_freeze_count())
            gc.collect()

    try:
        report = perform(bus, trajectory, keys, progress=collect_mid_show)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of song"
    assert frozen_mid_show[0] >= len(made_before)
    assert gc.get_freeze_count() == 0  # all of it back to the collector after the show


@pytest.mark.parametrize("retries", [3, 1])
def test_a_lost_reply_during_start_up_is_asked_again(retries):
    # One reply in 10 lost: the 8 pings and ~64 register writes of verify + configure each get
    # `tries` attempts; with one try each, start-up fails on the first lost reply.
    *_, server, bus, _ = setup(faults="drop=0.1,seed=1")
    bus.tries = retries
    try:
        if retries == 1:
            with pytest.raises(BusError, match=r"servo \d \(\w+\)"):
                bus.verify()
                bus.configure(profiled=False)
        else:
            bus.verify()
            bus.configure(profiled=False)
            assert all(servo.get("return_delay_time") == 0 for servo in server.sim.bus.servos.values())
    finally:
        bus.close()
        server.stop()


@pytest.mark.parametrize("handler", ["checked", "sdk"])
def test_a_late_reply_is_not_read_as_the_next_item(handler):
    # Every reply comes late (only when the next instruction goes out): each read first meets the
    # previous read's replies. The SDK's handler takes a Present Position reply as Hardware Error
    # Status (garbage bits: a false emergency stop); the driver's skips replies of another length.
    *_, server, bus, _ = setup(faults="late=1.0")
    if handler == "sdk":
        bus.packets = PacketHandler(2.0)
    truth = {sid: round(servo.motor) for sid, servo in server.sim.bus.servos.items()}
    try:
        results = []
        for _ in range(2):
            try:
                results.append((bus.read_items(PRESENT_POSITION, 4, signed=True), bus.hardware_errors()))
            except IndexError:  # the SDK slicing a 1-byte reply as 4 bytes
                results.append(None)
    finally:
        bus.close()
        server.stop()
    right = [r is not None and r[0] == truth and r[1] == {} for r in results]
    assert all(right) if handler == "checked" else not all(right)


def test_a_servo_that_stops_answering_stops_everything():
    plan, trajectory, recorder, server, bus, keys = setup(faults="silent=2@2.5")
    try:
        with pytest.raises(PerformanceStopped, match=r"servo 2 \(r_shoulder_roll\) stopped answering") as caught:
            perform(bus, trajectory, keys)
        assert caught.value.exit_code == 3
        time.sleep(0.05)
    finally:
        bus.close()
        server.stop()
    servos = server.sim.bus.servos
    assert all(not servos[sid].torque for sid in (1, 3, 4))  # the others: torque off
    check_never_outside_limits(recorder, RIG)


def test_overheating_stops_with_one_clear_line():
    plan, trajectory, recorder, server, bus, keys = setup(faults="overheat=3@2.5")
    try:
        with pytest.raises(PerformanceStopped, match=r"servo 3 \(r_elbow\): hardware error: overheating"):
            perform(bus, trajectory, keys)
    finally:
        bus.close()
        server.stop()


def test_two_percent_corrupted_replies_are_retried_and_the_song_finishes():
    plan, trajectory, recorder, server, bus, keys = setup(faults="corrupt=0.02,seed=4")
    try:
        report = perform(bus, trajectory, keys)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of song"
    check_never_outside_limits(recorder, RIG)


def test_a_value_outside_the_limits_is_never_sent():
    plan, trajectory, recorder, server, bus, keys = setup()
    try:
        joint = RIG.joints[0]
        low, high = joint.tick_limits()
        before = len(recorder.instructions)
        with pytest.raises(SafetyError, match="outside its limits"):
            bus.write_goals([high + 1] + [j.tick_limits()[0] for j in RIG.joints[1:]])
        assert len(recorder.instructions) == before
    finally:
        bus.close()
        server.stop()


def test_a_rig_that_does_not_match_the_bus_is_refused():
    plan, trajectory, recorder, server, bus, keys = setup()
    try:
        other = load_rig("upper-body-8")  # IDs 5–8 are not on this bus
        with pytest.raises(BusError, match="servo 5 .* does not answer"):
            DynamixelBus(bus.port, bus.packets, other).verify()
    finally:
        bus.close()
        server.stop()


@pytest.mark.parametrize("command", [["perform"], ["live", "--from-file"]])
def test_a_record_that_cannot_be_written_is_refused_before_the_show(command, tmp_path):
    record = tmp_path / "no such folder" / "r.npz"
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", *command, "--rig", "arm-torso-4", "--sim", "--quiet",
                          "--record", str(record)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [f"midi-dancer: error: {record}: cannot write (no folder "
                                               f"{record.parent})"]


def test_missing_port_is_one_clear_line():
    with pytest.raises(BusError, match="/dev/does-not-exist: no such port"):
        DynamixelBus.open(RIG, port_name="/dev/does-not-exist")


@pytest.mark.parametrize("how", ["SIGTERM", "Ctrl-C", "SIGTERM to the group"])
def test_a_stop_signal_ramps_to_rest_and_turns_torque_off(tmp_path, how):
    # Ctrl-C in a terminal (or `kill -- -PGID`) reaches the whole process group — the simulator's
    # process too, which must keep serving until the robot is at rest (before: SIGTERM killed it: a
    # traceback, exit 1, no report).
    song = tmp_path / "long.mid"
    short_midi(30).save(song)
    record, report = tmp_path / "rec.npz", tmp_path / "report.json"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "perform", str(song), "--rig", "arm-torso-4", "--sim",
                             "--no-music", "--quiet", "--record", str(record), "--report", str(report)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(6.0)
    if how == "SIGTERM":
        proc.send_signal(signal.SIGTERM)
    else:
        os.killpg(proc.pid, signal.SIGINT if how == "Ctrl-C" else signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    data = json.loads(report.read_text())
    assert data["ended"].startswith("stopped")
    from midi_dancer.robot.sim import load_recording

    rec = load_recording(record)
    assert not rec["torque"][-1].any()
    rest = RIG.rest_ticks()
    assert np.allclose(rec["position_ticks"][-1], rest, atol=3)


class FakeOutput:
    def __init__(self):
        self.sent = []

    def send(self, message):
        self.sent.append((time.monotonic(), message))

    def reset(self):
        pass


def test_the_music_goes_out_early_by_its_ports_latency_so_it_is_heard_with_the_motion():
    plan, trajectory, recorder, server, bus, keys = setup(midi=short_midi(2))
    port = FakeOutput()
    port.latency_s = 0.04  # e.g. the built-in synth's audio buffer
    music = MidiPlayer(port, midi_schedule(short_midi(2)), DeadlineClock(0.0))
    try:
        report = perform(bus, trajectory, keys, PerformOptions(audio_offset_s=0.01), music=music)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of song"
    assert music.offset_s == pytest.approx(report.start_ramp_s + 0.01 - 0.04)  # 10 ms later, 40 ms early
    assert all(actual >= scheduled - 1e-4 for scheduled, actual in music.sent)
    assert [m for _, m in port.sent] == [m for _, m in midi_schedule(short_midi(2))]


def test_midi_output_follows_the_schedule_on_the_performance_clock():
    midi = short_midi(2)
    schedule = midi_schedule(midi)
    port = FakeOutput()
    start = time.monotonic() + 0.05
    player = MidiPlayer(port, schedule, DeadlineClock(start), offset_s=0.1).start()
    player._thread.join(timeout=10)
    assert [m for _, m in port.sent] == [m for _, m in schedule]
    # Never early: each message leaves at or after its time on the shared clock.
    assert all(actual >= scheduled - 1e-4 for scheduled, actual in player.sent)
    assert len({m.type for _, m in port.sent} & {"note_on", "note_off"}) == 2


def test_perform_command_dry_run_and_exit_code_3(tmp_path, capsys):
    from midi_dancer.robot.cli import main

    song = tmp_path / "s.mid"
    short_midi(2).save(song)
    assert main(["perform", str(song), "--rig", "arm-torso-4", "--sim", "--no-music", "--quiet"]) == 0
    assert "servos (simulated truth): within" in capsys.readouterr().out
    assert main(["perform", str(song), "--rig", "arm-torso-4", "--sim", "--no-music", "--quiet",
                 "--faults", "overload=1@1.0"]) == 3
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == "midi-dancer: error: servo 1 (r_shoulder_pitch): hardware error: overload"
    assert main(["perform", str(song), "--record", "x.npz"]) == 2


def test_a_report_becomes_a_picture_of_planned_and_true_motion_beats_and_comm_errors(tmp_path, capsys):
    from midi_dancer.robot.cli import main

    song, report, picture = tmp_path / "s.mid", tmp_path / "r.json", tmp_path / "r.png"
    short_midi(3).save(song)
    assert main(["perform", str(song), "--rig", "arm-torso-4", "--sim", "--no-music", "--quiet",
                 "--faults", "drop=0.1,seed=2", "--report", str(report)]) == 0
    result = json.loads(report.read_text())
    motion = result["motion"]
    assert [j["name"] for j in motion["joints"]] == [j.name for j in RIG.joints]
    assert len(motion["t_s"]) > 20 and all(len(j["true_deg"]) == len(motion["t_s"]) for j in motion["joints"])
    for joint in motion["joints"]:  # the simulated servos follow the plan: true within a few degrees of planned
        gap = np.abs(np.array(joint["true_deg"]) - np.array(joint["planned_deg"]))
        assert np.median(gap) < 2.0, joint["name"]
    assert len(result["comm_error_t_s"]) == result["comm_errors"]  # 10 % of replies lost: a few reads fail
    assert all(0 <= t <= 3.5 for t in result["comm_error_t_s"])
    assert motion["beats_s"] and all(0 <= b <= 3.0 for b in motion["beats_s"])
    capsys.readouterr()
    assert main(["report", str(report), "-o", str(picture)]) == 0
    assert f"wrote {picture}: 4 joints over {len(motion['t_s'])} telemetry reads" in capsys.readouterr().out
    assert picture.read_bytes()[:4] == b"\x89PNG"
    # Anything else is one line naming the file.
    (tmp_path / "other.json").write_text(json.dumps({"ended": "start-up failed: no port"}))
    (tmp_path / "bad.json").write_text("{not json")
    for name, said in [("missing.json", "no such report"), ("bad.json", "not a JSON report"),
                       ("other.json", "no motion to draw")]:
        assert main(["report", str(tmp_path / name), "-o", str(picture)]) == 2
        err = capsys.readouterr().err
        assert f"{tmp_path / name}: {said}" in err and len(err.strip().splitlines()) == 1, err


def test_ports_command_lists_or_explains(capsys):
    from midi_dancer.robot.cli import main

    code = main(["ports"])
    captured = capsys.readouterr()
    if code == 0:
        assert "outputs:" in captured.out
    else:
        assert code == 2 and "no MIDI system available" in captured.err


def test_no_midi_system_warns_once_and_performs_silently():
    from midi_dancer.robot.midi.ports import open_output

    warnings = []
    port = open_output(None, warn=warnings.append)
    if port is None:
        assert len(warnings) == 1 and "performing without music" in warnings[0]
    else:
        port.close()


def test_music_reaches_a_jack_midi_port_in_order(jack_server, tmp_path):
    backend = mido.Backend("mido.backends.rtmidi/UNIX_JACK")
    try:
        listener = PolledJackInput("dancer-test-in")
    except Exception as exc:  # noqa: BLE001 - rtmidi raises its own error types
        pytest.skip(f"cannot open a JACK MIDI port here ({exc})")
    song = tmp_path / "s.mid"
    midi = short_midi(2)
    midi.save(song)
    target = next(n for n in backend.get_output_names() if "dancer-test-in" in n)
    env = {**os.environ, "MIDO_BACKEND": "mido.backends.rtmidi/UNIX_JACK"}
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "perform", str(song), "--rig", "arm-torso-4", "--sim",
                          "--quiet", "--midi-out", target], capture_output=True, text=True, env=env, timeout=120)
    listener.close()
    assert run.returncode == 0, run.stderr
    heard = note_events([m for _, m in listener.received])
    assert heard == note_events([m for _, m in midi_schedule(midi)])  # every note, in order
