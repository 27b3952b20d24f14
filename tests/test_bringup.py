"""Rig bring-up against the simulated bus: scan finds every servo at every baud rate."""

import json
import sys

import pytest
from midi_dancer.robot.bus.scan import scan
from midi_dancer.robot.cli import main
from midi_dancer.robot.sim import PtyServer, SimulatedBus, parse_faults

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")


@pytest.fixture
def mixed_bus():
    """Servos 1 and 2 at 1 Mbaud, servo 7 still new at 57600 baud, servo 2 overloaded."""
    sim = SimulatedBus.from_servos([(1, "XL430-W250", 2048.0), (2, "XM430-W350", 1000.0), (7, "XL330-M288", 3000.0)],
                                   baud=1_000_000, faults=parse_faults("overload=2@0.0"))
    sim.bus.servos[7].set("baud_rate", 1)  # 57600
    server = PtyServer(sim).start()
    yield server
    server.stop()


def test_scan_finds_every_servo_at_its_baud(mixed_bus):
    found = scan(mixed_bus.path, (57600, 1_000_000))
    assert [(s.servo_id, s.model, s.baud) for s in found] == [
        (7, "XL330-M288", 57600), (1, "XL430-W250", 1_000_000), (2, "XM430-W350", 1_000_000)]
    by_id = {s.servo_id: s for s in found}
    assert by_id[1].position_ticks == 2048 and by_id[1].voltage_v == pytest.approx(11.1)
    assert by_id[7].voltage_v == pytest.approx(5.0) and by_id[2].errors == "overload"


def test_scan_command(mixed_bus, capsys):
    assert main(["scan", "--port", mixed_bus.path, "--baud", "all", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert sorted(s["servo_id"] for s in data["servos"]) == [1, 2, 7]
    assert main(["scan", "--port", mixed_bus.path, "--baud", "115200"]) == 4  # nobody answered: not ready
    assert "no servo answered" in capsys.readouterr().out
    assert main(["scan", "--port", mixed_bus.path, "--baud", "12345"]) == 2
    assert main(["scan", "--port", "/dev/does-not-exist"]) == 4
    assert "no such port" in capsys.readouterr().err


def test_check_reports_each_problem_and_a_verdict(capsys):
    assert main(["check", "--sim", "--rig", "arm-torso-4"]) == 0
    out = capsys.readouterr().out
    assert "verdict: READY (with warnings)" in out and "latency_ms is 0" in out


def test_check_finds_a_wrong_model_a_missing_servo_and_an_error():
    from midi_dancer.robot.bus.check import check_rig
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.rig import load_rig

    rig = load_rig("arm-torso-4")
    sim = SimulatedBus.from_servos([(1, "XL430-W250", 2048.0), (2, "XM430-W350", 2048.0), (3, "XL430-W250", 2300.0)],
                                   faults=parse_faults("overheat=3@0.0"))
    with PtyServer(sim) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)
        findings = {f.subject.split()[1]: f for f in check_rig(bus) if f.level == "fail"}
        bus.close()
    assert "XM430-W350, the rig says XL430-W250" in findings["2"].text
    assert "overheating" in findings["3"].text
    assert "does not answer" in findings["4"].text


def test_latency_measurement_recovers_the_simulated_dead_time(tmp_path):
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.bus.latency import measure_latency, rig_latency_ms, write_latency
    from midi_dancer.robot.rig import CALIBRATION_DIR, load_rig
    from midi_dancer.robot.sim import simulated_bus

    rig = load_rig("arm-torso-4")
    sim = simulated_bus(rig)
    for servo in sim.bus.servos.values():
        servo.dead_time_s = 0.010
    with PtyServer(sim) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)
        results = measure_latency(bus, steps=3)
        bus.close()
    latency = rig_latency_ms(results)
    assert 8.0 <= latency <= 14.0, results  # 10 ms dead time, plus the first tick of motion
    assert all(not s.torque for s in sim.bus.servos.values())  # left with torque off
    copy = tmp_path / "mine.toml"
    copy.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text())
    write_latency(copy, latency)
    assert load_rig(copy).latency_ms == pytest.approx(round(latency, 1))
    assert "# filled in by `midi-dancer calibrate --latency`" in copy.read_text()  # comments kept


@pytest.fixture
def new_servo_bus():
    """Servo 5 already set up at 1 Mbaud; a new servo (ID 1, 57600 baud) just plugged in."""
    sim = SimulatedBus.from_servos([(5, "XL430-W250", 2048.0), (1, "XL430-W250", 1024.0)], baud=1_000_000)
    sim.bus.servos[1].set("baud_rate", 1)
    server = PtyServer(sim).start()
    yield sim, server
    server.stop()


def test_setup_changes_id_and_baud_after_confirmations(new_servo_bus, monkeypatch, capsys):
    import io

    sim, server = new_servo_bus
    monkeypatch.setattr("sys.stdin", io.StringIO("y\ny\n"))
    assert main(["setup", "--port", server.path, "--id", "6", "--baud", "1000000"]) == 0
    out = capsys.readouterr().out
    assert out.count("[y/N]") == 2 and "servo 6 (XL430-W250) answers at 1000000 baud" in out
    assert 6 in sim.bus.servos and sim.bus.servos[6].get("baud_rate") == 3


def test_setup_refuses_a_duplicate_id(new_servo_bus, capsys):
    sim, server = new_servo_bus
    assert main(["setup", "--port", server.path, "--id", "5", "--baud", "1000000", "--yes"]) == 2
    assert "ID 5 is already used by another servo" in capsys.readouterr().err
    assert sorted(sim.bus.servos) == [1, 5]


def test_setup_answering_no_changes_nothing(new_servo_bus, monkeypatch, capsys):
    import io

    sim, server = new_servo_bus
    sim.bus.servos[1].set("torque_enable", 1)
    monkeypatch.setattr("sys.stdin", io.StringIO("n\n"))
    assert main(["setup", "--port", server.path, "--id", "9"]) == 0
    assert "nothing changed" in capsys.readouterr().out and sorted(sim.bus.servos) == [1, 5]
    assert sim.bus.servos[1].get("torque_enable") == 1  # before: torque went off before the question


def test_hand_guided_calibration_recovers_offsets_and_directions(tmp_path):
    from midi_dancer.robot.bus.calibrate import calibrate_joint, write_calibration
    from midi_dancer.robot.bus.driver import DynamixelBus
    from midi_dancer.robot.rig import CALIBRATION_DIR, load_rig

    rig_file = tmp_path / "mine.toml"
    rig_file.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text())
    rig = load_rig(rig_file)
    # The real robot: each servo's zero and direction differ from the file's guesses.
    truth = {1: (1900, -1, -30.0, 120.0), 2: (2200, 1, -60.0, 90.0), 3: (2000, -1, 0.0, 125.0), 4: (2100, 1, -40.0, 40.0)}
    sim = SimulatedBus.from_servos([(j.servo_id, j.model.name, float(truth[j.servo_id][0])) for j in rig.joints])
    with PtyServer(sim) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)

        def scripted_user(joint):
            zero, direction, low, high = truth[joint.servo_id]
            poses = iter([0.0, 10.0, low, high])

            def prompt(text, reading):
                angle = next(poses)  # the user moves the joint by hand to the asked pose
                servo = sim.bus.servos[joint.servo_id]
                servo.hand_position = zero + direction * angle * 4096 / 360
                sim.advance(sim.time_s + 0.05)
                time.sleep(0.02)

            return prompt

        import time

        for joint in rig.joints:
            write_calibration(rig_file, calibrate_joint(bus, joint, scripted_user(joint)))
        bus.close()
    calibrated = load_rig(rig_file)
    for joint in calibrated.joints:
        zero, direction, low, high = truth[joint.servo_id]
        assert abs(joint.zero_tick - zero) <= 1 and joint.direction == direction, joint.name
        assert joint.min_deg == pytest.approx(low, abs=0.5) and joint.max_deg == pytest.approx(high, abs=0.5)
    assert "# Rig file reference: docs/rig-file.md" in rig_file.read_text()  # the comments are kept


def test_serial_ports_mark_the_adapters(monkeypatch, capsys):
    from types import SimpleNamespace

    from serial.tools import list_ports

    listed = [SimpleNamespace(device="/dev/ttyUSB0", description="USB <-> Serial Converter", vid=0x0403, pid=0x6014),
              SimpleNamespace(device="/dev/ttyACM0", description="OpenCR", vid=0x0483, pid=0x5740),
              SimpleNamespace(device="/dev/ttyS0", description="n/a", vid=None, pid=None)]
    monkeypatch.setattr(list_ports, "comports", lambda: listed)
    assert main(["ports", "--serial"]) == 0
    out = capsys.readouterr().out
    assert "/dev/ttyUSB0" in out and "0403:6014" in out and "U2D2" in out
    assert "0483:5740" in out and "usb serial" in out


def test_find_port_names_the_one_that_went_away(monkeypatch, capsys):
    from midi_dancer.robot.bus.serial_ports import SerialPort, find_new_port

    usb, acm = SerialPort("/dev/ttyUSB0", "", 0x0403, 0x6014), SerialPort("/dev/ttyACM0", "", 1, 2)
    states = iter([[usb, acm], [acm]])
    prompts = []
    assert find_new_port(prompts.append, lambda: next(states)) == "/dev/ttyUSB0"
    assert "Unplug" in prompts[0] and "/dev/ttyUSB0" in prompts[1]
    states = iter([[usb, acm], [usb, acm]])
    with pytest.raises(LookupError, match="no port went away"):
        find_new_port(prompts.append, lambda: next(states))
    monkeypatch.setattr("builtins.input", lambda prompt: (_ for _ in ()).throw(EOFError()))
    assert main(["ports", "--find"]) == 2
    assert "--find needs a terminal" in capsys.readouterr().err
