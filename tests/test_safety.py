"""Safety and data (issue "Safety and data first"): no unnoticed stops, no false stops, no lost reports,
never the wrong joint. One test (or more) per finding of the audit."""

import json
import sys
import textwrap
import time

import numpy as np
import pytest
from midi_dancer.robot.perform import PerformanceStopped, perform
from midi_dancer.robot.safety import StopRequest

from tests.test_perform import RIG, setup

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")


def at_rest_and_limp(server, rig, tolerance_deg: float = 5.0) -> bool:
    """Every simulated servo has torque off and stands within `tolerance_deg` of its rest pose."""
    servos = server.sim.bus.servos
    rest = dict(zip((j.servo_id for j in rig.joints), rig.rest_ticks(), strict=True))
    return all(not s.torque and abs(s.motor - rest[sid]) * 360 / 4096 <= tolerance_deg for sid, s in servos.items())


# 1. A watchdog trip near the end -------------------------------------------------------------------
@pytest.mark.realtime
def test_a_controller_frozen_near_the_end_is_a_safety_stop_and_the_robot_still_ends_at_rest():
    # The controller freezes for 0.5 s, 0.4 s before the end: the 200 ms Bus Watchdog stops the servos
    # (they hold where they are and ignore goals). Before: nothing noticed, the ramp to rest was ignored,
    # torque went off mid-pose and the run ended "end of song". Now: found before the ramp to rest,
    # cleared, ramped to rest from where the servos stopped, and reported as a safety stop.
    plan, trajectory, recorder, server, bus, keys = setup()
    end = float(trajectory.times_s[-1])
    frozen: list[float] = []

    def freeze(t, report) -> None:
        if not frozen and t >= end - 0.4:
            frozen.append(t)
            time.sleep(0.5)

    try:
        with pytest.raises(PerformanceStopped, match=r"bus watchdog tripped") as caught:
            perform(bus, trajectory, keys, progress=freeze)
        time.sleep(0.05)
    finally:
        bus.close()
        server.stop()
    assert frozen and caught.value.exit_code == 3
    report = caught.value.report
    assert report is not None and report.ended.startswith("safety stop: servo")
    assert at_rest_and_limp(server, RIG)


@pytest.mark.realtime
def test_a_stop_request_during_the_ramp_to_rest_turns_torque_off_where_the_robot_is():
    plan, trajectory, recorder, server, bus, keys = setup()
    stop = StopRequest()

    def stop_twice(t, report) -> None:
        if t >= 1.0 and stop.count == 0:
            stop.request()  # the first Ctrl-C: back to rest ...
            threading_timer(0.3, stop.request)  # ... and a second one during that ramp

    try:
        with pytest.raises(PerformanceStopped, match=r"stopped again during the ramp to rest"):
            perform(bus, trajectory, keys, stop=stop, progress=stop_twice)
        time.sleep(0.05)
    finally:
        bus.close()
        server.stop()
    assert not any(s.torque for s in server.sim.bus.servos.values())


def threading_timer(delay_s: float, action) -> None:
    import threading

    timer = threading.Timer(delay_s, action)
    timer.daemon = True
    timer.start()


@pytest.mark.realtime
def test_a_performance_that_ends_normally_is_verified_at_rest():
    plan, trajectory, recorder, server, bus, keys = setup()
    try:
        report = perform(bus, trajectory, keys)
        time.sleep(0.05)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of song" and at_rest_and_limp(server, RIG)
    assert np.isfinite(report.duration_s)


# 2. NaN and inf in rig and style files ----------------------------------------------------------------
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("key", ["shoulder_mm", "upper_arm_mm", "max_velocity_dps", "control_hz"])
def test_a_non_finite_number_in_a_rig_file_is_refused_naming_the_key(key, value):
    from midi_dancer.robot.rig import RigError, resolve_rig_path, rig_from_toml

    text = resolve_rig_path("upper-body-8").read_text()
    if key == "shoulder_mm":
        text = text.replace("shoulder_mm = [-95.0, 0.0, 0.0]", f"shoulder_mm = [{value}, 0.0, 0.0]")
    elif key == "upper_arm_mm":
        text = text.replace("upper_arm_mm = 110.0", f"upper_arm_mm = {value}", 1)
    elif key == "max_velocity_dps":
        text = text.replace("max_velocity_dps = 240.0", f"max_velocity_dps = {value}", 1)
    else:
        text = text.replace("control_hz = 50.0", f"control_hz = {value}")
    with pytest.raises(RigError, match=rf"{key}: must be .*finite"):
        rig_from_toml(text, "r.toml")


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_a_non_finite_number_in_a_style_file_is_refused(value):
    from midi_dancer.planner.style import StyleError, style_from_toml

    with pytest.raises(StyleError, match=r"swing: must be a finite number"):
        style_from_toml(f"swing = {value}\n", "s.toml")


def test_no_conversion_to_ticks_accepts_a_non_finite_angle():
    from midi_dancer.robot.rig import angle_to_ticks

    joint = RIG.joints[0]
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match="not a finite number"):
            joint.to_ticks(np.array([0.0, bad]))
        with pytest.raises(ValueError, match="not a finite number"):
            angle_to_ticks(2048, 1, np.array([bad]))


def test_retarget_refuses_a_rig_whose_kinematics_give_nan():
    # A rig built in code (the loader refuses NaN) with a NaN shoulder: no NaN angle reaches a file or the bus.
    import dataclasses

    from midi_dancer.planner.motion import plan_motion
    from midi_dancer.planner.music import melody_of, song_from_midi
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.rig.retarget import RetargetError, retarget

    from tests.test_perform import short_midi

    rig = load_rig("upper-body-8")
    arms = dict(rig.arms, right=dataclasses.replace(rig.arms["right"], shoulder_mm=(np.nan, 0.0, 0.0)))
    plan = plan_motion(melody_of(song_from_midi(short_midi(), "short.mid")))
    with pytest.raises(RetargetError, match="not numbers"):
        retarget(plan, dataclasses.replace(rig, arms=arms))


# 4. Rigs that validate but cannot perform -------------------------------------------------------------
def edited_rig(*edits: tuple[str, str]):
    from midi_dancer.robot.rig import resolve_rig_path, rig_from_toml

    text = resolve_rig_path("upper-body-8").read_text()
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    return rig_from_toml(text, "r.toml")


@pytest.mark.parametrize("edits, message", [
    ((("control_hz = 50.0", "control_hz = 2.0"),), r"bus.control_hz: 2 Hz is outside 10…1000"),
    ((("control_hz = 50.0", "control_hz = 1000.0"),),
     r"1000 Hz needs 2.0 ms of wire time per frame for 8 servos at 1000000 baud .* lower control_hz to 255"),
    ((("baud = 1000000", "baud = 9600"),), r"at 9600 baud .*: raise the baud rate"),
    ((("max_velocity_dps = 240.0", "max_velocity_dps = 0.001"),),
     r"joints\[0\] \('r_shoulder_pitch'\).max_velocity_dps: 0.001 deg/s makes a ramp .* take 900000 s"),
])
def test_a_rig_the_bus_cannot_carry_is_refused(edits, message):
    from midi_dancer.robot.rig import RigError

    with pytest.raises(RigError, match=message):
        edited_rig(*edits)


def test_the_rigs_that_can_perform_still_load():
    assert edited_rig(("control_hz = 50.0", "control_hz = 250.0")).control_hz == 250.0
    assert edited_rig(("baud = 1000000", "baud = 57600"), ("control_hz = 50.0", "control_hz = 14.0")).baud == 57600


@pytest.mark.realtime
def test_a_stop_request_during_the_start_ramp_ends_it_and_ramps_back_to_rest():
    # Before: the start ramp never looked at the stop event (a slow joint's ramp could run for hours).
    plan, trajectory, recorder, server, bus, keys = setup()
    stop = StopRequest()
    threading_timer(0.6, stop.request)
    try:
        report = perform(bus, trajectory, keys, stop=stop)
        time.sleep(0.05)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "stopped (Ctrl-C / SIGTERM) during the start ramp" and report.frames == 0
    assert at_rest_and_limp(server, RIG)


# 3. Two controllers on one port; a lost link ----------------------------------------------------------
def test_a_second_controller_on_the_same_port_is_refused():
    from midi_dancer.robot.bus.driver import BusError, DynamixelBus
    from midi_dancer.robot.sim import PtyServer, simulated_bus

    server = PtyServer(simulated_bus(RIG)).start()
    first = DynamixelBus.open(RIG, port_name=server.path)
    try:
        with pytest.raises(BusError, match=r"port busy: another program is using it") as caught:
            DynamixelBus.open(RIG, port_name=server.path)
        assert caught.value.exit_code == 4
        first.verify()  # the first keeps its bus
    finally:
        first.close()
        server.stop()


def perform_cli(tmp_path, *extra: str) -> tuple[int, dict]:
    from midi_dancer.robot.cli import main

    report = tmp_path / "report.json"
    code = main(["perform", "--sim", "--rig", "arm-torso-4", "--no-music", "--quiet", "--report", str(report),
                 *extra])
    return code, json.loads(report.read_text())


@pytest.mark.realtime
def test_a_lost_link_mid_song_is_a_safety_stop_with_its_report(tmp_path, capsys):
    # Before: a pyserial traceback, exit 1, no report.
    code, report = perform_cli(tmp_path, "--faults", "unplug=4")
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and report["exit_code"] == 3
    assert err[-1].startswith("midi-dancer: error: ") and "the link to the servos was lost" in err[-1]
    assert report["ended"].startswith("safety stop: ") and "link to the servos was lost" in report["ended"]
    assert 0 < report["frames"] < 24 * 50
    # A partial show is compared with the part performed only (before: the whole plan, tens of degrees).
    assert max(report["simulated"]["fidelity_rms_deg"].values()) < 5.0


# 5. Reports on every exit path -------------------------------------------------------------------------
@pytest.mark.realtime
def test_a_safety_stop_writes_the_report(tmp_path):
    code, report = perform_cli(tmp_path, "--faults", "overheat=2@4")
    assert code == 3 and "hardware error: overheating" in report["ended"] and report["frames"] > 0
    last = report["last_telemetry"]  # the last good state: where the robot was
    assert 0 < last["t_s"] <= report["duration_s"] + 0.1 and len(last["ticks"]) == 4


@pytest.mark.realtime
def test_a_live_safety_stop_writes_the_report(tmp_path, capsys):
    from midi_dancer.robot.cli import main

    path = tmp_path / "live.json"
    code = main(["live", "--sim", "--rig", "arm-torso-4", "--from-file", "", "--duration", "10", "--quiet",
                 "--faults", "overheat=2@4", "--report", str(path)])
    report = json.loads(path.read_text())
    assert code == 3 and report["exit_code"] == 3
    assert report["ended"].startswith("safety stop: servo 2 (r_shoulder_roll): hardware error: overheating")
    assert "hardware error: overheating" in capsys.readouterr().err


@pytest.mark.realtime
def test_a_start_up_failure_writes_the_report_and_is_not_a_user_error(tmp_path, capsys):
    code, report = perform_cli(tmp_path, "--faults", "silent=3@0")
    assert code == 4 and report["exit_code"] == 4
    assert report["ended"].startswith("start-up failed: servo 3 (r_elbow) does not answer")


@pytest.mark.parametrize("output, message", [
    ("missing-folder/r.json", "cannot write (no folder"),
    ("r.txt", "the output must end in .json"),
    ("r", "the output must end in .json"),
    ("SONG", "is an input of this command"),
])
def test_a_bad_report_path_is_refused_before_the_show(tmp_path, capsys, output, message):
    from midi_dancer.robot.cli import main

    from tests.test_perform import short_midi

    song = tmp_path / "song.mid"
    short_midi().save(song)
    before = song.read_bytes()
    output = str(song) if output == "SONG" else str(tmp_path / output)
    started = time.monotonic()
    assert main(["perform", str(song), "--sim", "--rig", "arm-torso-4", "--no-music", "--report", output]) == 2
    assert message in capsys.readouterr().err and time.monotonic() - started < 10  # no show was played
    assert song.read_bytes() == before


# 8. No command overwrites its input; outputs go exactly where asked ------------------------------------
@pytest.fixture
def song_file(tmp_path):
    from tests.test_perform import short_midi

    song = tmp_path / "song.mid"
    short_midi().save(song)
    return song


@pytest.mark.parametrize("argv, message", [
    (["retarget", "SONG", "--rig", "arm-torso-4", "-o", "SONG"], "is an input of this command"),
    (["animate", "SONG", "-o", "SONG"], "is an input of this command"),
    (["animate", "SONG", "--preview", "SONG"], "is an input of this command"),
    (["plot", "SONG", "-o", "NAME"], "the output must end in .png or .svg or .pdf"),
    (["report", "SONG", "-o", "SONG"], "is an input of this command"),
    (["report", "SONG", "-o", "NAME.json"], "the output must end in .png or .svg or .pdf"),
    (["retarget", "SONG", "--rig", "arm-torso-4", "-o", "NAME.mid"], "the output must end in .csv or .npz"),
    (["animate", "SONG", "-o", "NAME.txt"], "the output must end in .bvh"),
    (["demo-song", "-o", "NAME"], "the output must end in .mid or .midi"),
    (["perform", "SONG", "--sim", "--record", "NAME"], "the output must end in .npz"),
    (["sim", "--record", "NAME"], "the output must end in .npz"),
])
def test_outputs_never_destroy_an_input_and_keep_the_name_given(tmp_path, song_file, capsys, argv, message):
    from midi_dancer.robot.cli import main

    before = song_file.read_bytes()
    argv = [str(song_file) if a == "SONG" else str(tmp_path / a) if a.startswith("NAME") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert song_file.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["song.mid"]  # nothing else was written


@pytest.mark.realtime
def test_sim_keeps_its_record_on_sigterm(tmp_path):
    import signal
    import subprocess

    record = tmp_path / "sim.npz"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "sim", "--record", str(record)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().startswith("simulating") and proc.stdout.readline().startswith("port: ")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "recorded" in out and record.is_file()


def test_a_stop_request_sees_a_signal_that_another_thread_took():
    """A process-wide signal may land on any thread; Python runs its handler in the main thread, which a
    plain Event's wait never wakes for (`sim` ignored SIGTERM about one time in ten). Here the signal is
    sent to a worker thread on purpose: the main thread's StopRequest.wait() still returns."""
    import subprocess

    code = textwrap.dedent("""
        import signal, threading, time
        from midi_dancer.robot.safety.stops import StopRequest
        stop = StopRequest()
        signal.signal(signal.SIGTERM, lambda *_: stop.request())
        def taken_here():
            time.sleep(0.3)
            signal.pthread_kill(threading.get_ident(), signal.SIGTERM)
            time.sleep(60)
        threading.Thread(target=taken_here, daemon=True).start()
        print(stop.wait(), stop.count, flush=True)
    """)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert run.stdout.split() == ["True", "1"], run.stderr


# 6. check and scan read through the checked handler, with retries --------------------------------------
def test_check_reads_right_when_every_reply_comes_late():
    # Every reply is held back until the next instruction: the SDK's readTxRx took the previous read's
    # reply (an IndexError in read4ByteTxRx, or "at tick 0, outside its limits" → a false NOT READY).
    from midi_dancer.robot.bus.check import check_rig
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.sim import PtyServer, parse_faults, simulated_bus

    findings = {}
    for faults in ("", "late=1.0"):
        server = PtyServer(simulated_bus(RIG, faults=parse_faults(faults))).start()
        bus = DynamixelBus.open(RIG, port_name=server.path)
        try:
            findings[faults] = [(f.level, f.subject, f.text) for f in check_rig(bus)]
        finally:
            bus.close()
            server.stop()
    assert findings["late=1.0"] == findings[""]
    assert not any(level == "fail" for level, *_ in findings[""])


def test_an_unreadable_value_is_a_failing_line_never_none(monkeypatch, capsys):
    from midi_dancer.robot.bus.check import EEPROM_BLOCK
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.cli import main

    real = DynamixelBus.read_block

    def read_block(self, joint, address, length):
        return None if joint.servo_id == 2 and address == EEPROM_BLOCK[0] else real(self, joint, address, length)

    monkeypatch.setattr(DynamixelBus, "read_block", read_block)
    assert main(["check", "--sim", "--rig", "arm-torso-4"]) == 4
    out = capsys.readouterr().out
    assert "None" not in out and "FAIL     servo 2 (r_shoulder_roll): cannot read temperature limit, max voltage" in out
    assert "verdict: NOT READY" in out


def test_check_json(capsys):
    from midi_dancer.robot.cli import main

    assert main(["check", "--sim", "--rig", "arm-torso-4", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "READY" and data["servos"] == 4 and data["failing"] == 0
    assert {f["level"] for f in data["findings"]} <= {"ok", "warning"}


# 7. calibrate writes the right joint, keeps the file, never a default rig --------------------------------
def arm_torso_text() -> str:
    from midi_dancer.robot.rig import CALIBRATION_DIR

    return (CALIBRATION_DIR / "arm-torso-4.toml").read_text()


ELBOW = '[[joints]]\nname = "r_elbow"\n'


@pytest.mark.parametrize("layout", ["header comment", "indented", "literal string", "name comment", "crlf"])
def test_calibration_is_written_into_the_named_joint_whatever_the_layout(tmp_path, layout):
    # Before: the writer split the file on lines that are exactly `[[joints]]`: with a comment on that
    # line, calibrating r_elbow wrote into r_shoulder_pitch; the other layouts gave up after the hand steps.
    from midi_dancer.robot.bus.calibrate import JointCalibration, write_calibration
    from midi_dancer.robot.rig import load_rig

    text = arm_torso_text()
    assert ELBOW in text
    if layout == "header comment":
        text = text.replace("[[joints]]\n", "[[joints]]  # a joint\n")
    elif layout == "indented":
        text = text.replace(ELBOW, '[[joints]]\n    name = "r_elbow"\n').replace("\nzero_tick", "\n    zero_tick")
    elif layout == "literal string":
        text = text.replace('name = "r_elbow"', "name = 'r_elbow'")
    elif layout == "name comment":
        text = text.replace('name = "r_elbow"', 'name = "r_elbow"   # the right elbow')
    path = tmp_path / "mine.toml"
    path.write_bytes((text.replace("\n", "\r\n") if layout == "crlf" else text).encode())
    before = load_rig(path)
    write_calibration(path, JointCalibration("r_elbow", 2100, -1, 5.0, 120.0))
    after = load_rig(path)
    for old, new in zip(before.joints, after.joints, strict=True):
        if new.name == "r_elbow":
            assert (new.zero_tick, new.direction, new.min_deg, new.max_deg) == (2100, -1, 5.0, 120.0)
        else:
            assert new == old  # no other joint touched
    written = path.read_bytes().decode()
    assert written.count("\r\n") == (written.count("\n") if layout == "crlf" else 0)  # line endings kept
    assert "# Rig file reference: docs/rig-file.md" in written
    assert path.with_name("mine.toml.bak").read_bytes() == (text.replace("\n", "\r\n") if layout == "crlf"
                                                            else text).encode()


def test_a_calibration_that_would_not_load_is_refused_and_the_file_unchanged(tmp_path):
    from midi_dancer.robot.bus.calibrate import JointCalibration, write_calibration
    from midi_dancer.robot.rig import RigError

    path = tmp_path / "mine.toml"
    path.write_text(arm_torso_text())
    before = path.read_bytes()
    with pytest.raises(RigError, match=r"joints\[2\] \('r_elbow'\)\.max_deg: 300 deg is tick"):
        write_calibration(path, JointCalibration("r_elbow", 2048, 1, 0.0, 300.0))
    assert path.read_bytes() == before and not path.with_name("mine.toml.bak").exists()


def test_write_latency_writes_what_it_says(tmp_path):
    from midi_dancer.robot.bus.latency import write_latency
    from midi_dancer.robot.rig import load_rig

    path = tmp_path / "mine.toml"
    path.write_text(arm_torso_text().replace("latency_ms = 0.0", "latency_ms = 1_0.0"))
    write_latency(path, 7.26)
    assert load_rig(path).latency_ms == 7.3 and "latency_ms = 7.3" in path.read_text()


@pytest.mark.parametrize("argv", [["calibrate", "--sim", "--latency"], ["calibrate", "--sim"]])
def test_calibrate_never_writes_a_default_rig(argv, capsys):
    from midi_dancer.robot.cli import main
    from midi_dancer.robot.rig import CALIBRATION_DIR

    shipped = {p: p.read_bytes() for p in CALIBRATION_DIR.glob("*.toml")}
    assert main([*argv, "--rig", "arm-torso-4"]) == 2
    assert "is a default rig: copy it to your own file first" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in CALIBRATION_DIR.glob("*.toml")} == shipped


def test_a_failed_group_read_names_the_silent_servo_without_pinging_each():
    # Before: the driver pinged every servo one by one (~35 ms per silent one, ~310 ms for 8) to name
    # the silent one, while no goal was written: the others' 200 ms Bus Watchdog tripped.
    from midi_dancer.robot.bus.driver import BusError, DynamixelBus
    from midi_dancer.robot.dynamixel import protocol as p
    from midi_dancer.robot.dynamixel.control_table import PRESENT_POSITION
    from midi_dancer.robot.sim import PtyServer, Recorder, parse_faults, simulated_bus

    recorder = Recorder()
    server = PtyServer(simulated_bus(RIG, faults=parse_faults("silent=3@0"), recorder=recorder)).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    try:
        with pytest.raises(BusError, match=r"servo 3 \(r_elbow\) stopped answering"):
            bus.read_items(PRESENT_POSITION, 4, signed=True)
    finally:
        bus.close()
        server.stop()
    parser = p.PacketParser()
    sent = [packet.instruction for raw in recorder.instructions for packet in parser.feed(bytes.fromhex(raw[1]), 0.0)]
    assert sent == [p.SYNC_READ] * bus.tries  # the three tries, and no ping


# 9. A starved simulator is not a silent servo -------------------------------------------------------------
def read_while_the_simulator_is_frozen(server, bus, freeze_s: float = 0.6) -> np.ndarray:
    """Present positions read while the simulator's process is stopped (SIGSTOP) for `freeze_s`: what a
    loaded machine does to it for a few hundred milliseconds."""
    import os
    import signal

    pid = server._process.pid
    os.kill(pid, signal.SIGSTOP)
    threading_timer(freeze_s, lambda: os.kill(pid, signal.SIGCONT))
    return bus.present_ticks()


@pytest.mark.realtime
def test_a_starved_simulator_is_waited_for_not_called_silent():
    # Before: a simulator process not scheduled for ~350 ms beside busy processes made the controller's
    # reads time out: "stopped answering", a false safety stop of the dry run.
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.sim import SimProcess

    with SimProcess(RIG) as server:
        bus = DynamixelBus.open(RIG, port_name=server.path)
        try:
            at_rest = bus.present_ticks()
            ticks = read_while_the_simulator_is_frozen(server, bus)
            assert bus.port.starvation_excused_s > 0.3  # it waited for the simulator, within one read
            assert np.abs(ticks - at_rest).max() <= 2
        finally:
            bus.close()


@pytest.mark.realtime
def test_a_port_without_a_simulators_heartbeat_keeps_the_sdks_timeouts():
    # A real adapter keeps no heartbeat: the same silence is a failed read, exactly as strict as before.
    from midi_dancer.robot.bus.driver import BusError, DynamixelBus
    from midi_dancer.robot.dynamixel.heartbeat import heartbeat_path
    from midi_dancer.robot.sim import SimProcess

    with SimProcess(RIG) as server:
        heartbeat_path(server.path).unlink()
        bus = DynamixelBus.open(RIG, port_name=server.path)
        try:
            assert bus.port.simulator is None
            with pytest.raises(BusError, match="stopped answering"):
                read_while_the_simulator_is_frozen(server, bus)
            assert bus.port.starvation_excused_s == 0
        finally:
            bus.close()


def test_a_silent_simulated_servo_is_still_silent():
    # The simulator runs (its heartbeat is fresh): a servo that does not answer is not excused.
    from midi_dancer.robot.bus.driver import BusError, DynamixelBus
    from midi_dancer.robot.sim import PtyServer, parse_faults, simulated_bus

    server = PtyServer(simulated_bus(RIG, faults=parse_faults("silent=3@0"))).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    try:
        assert bus.port.simulator is not None
        with pytest.raises(BusError, match=r"servo 3 \(r_elbow\) stopped answering"):
            bus.present_ticks()
        assert bus.port.starvation_excused_s < 0.3
    finally:
        bus.close()
        server.stop()


def test_a_heartbeat_is_found_only_for_a_live_simulator(tmp_path):
    import struct

    from midi_dancer.robot.dynamixel.heartbeat import HeartbeatReader, HeartbeatWriter, heartbeat_path

    assert HeartbeatReader.find("/dev/ttyUSB-no-such-adapter") is None
    writer = HeartbeatWriter(str(tmp_path / "pty"), now=100.0)
    try:
        reader = HeartbeatReader.find(str(tmp_path / "pty"))
        assert reader.starved_s(100.005) == 0  # a look 5 ms ago: running
        assert reader.starved_s(100.5) == pytest.approx(0.5)  # not run for 0.5 s: starved meanwhile
        writer.beat(100.6, 0.6)
        assert reader.starved_s(100.601) == pytest.approx(0.6)
        reader.close()
        with open(heartbeat_path(str(tmp_path / "pty")), "r+b") as file:  # a simulator that died
            file.seek(8)
            file.write(struct.pack("<q", 2**22 + 12345))
        assert HeartbeatReader.find(str(tmp_path / "pty")) is None
    finally:
        writer.close()
    assert not heartbeat_path(str(tmp_path / "pty")).exists()
