"""Rig bring-up against the simulated bus: scan finds every servo at every baud rate."""

import json
import sys

import pytest

from robot.cli import main
from robot.dynamixel.scan import scan
from robot.sim import PtyServer, SimulatedBus, parse_faults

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
    assert main(["scan", "--port", mixed_bus.path, "--baud", "115200"]) == 1
    assert "no servo answered" in capsys.readouterr().out
    assert main(["scan", "--port", mixed_bus.path, "--baud", "12345"]) == 2
    assert main(["scan", "--port", "/dev/does-not-exist"]) == 2
    assert "no such port" in capsys.readouterr().err


def test_check_reports_each_problem_and_a_verdict(capsys):
    assert main(["check", "--sim", "--rig", "arm-torso-4"]) == 0
    out = capsys.readouterr().out
    assert "verdict: READY (with warnings)" in out and "latency_ms is 0" in out


def test_check_finds_a_wrong_model_a_missing_servo_and_an_error():
    from robot.dynamixel.check import check_rig
    from robot.dynamixel.driver import DynamixelBus
    from robot.rig import load_rig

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
    from robot.dynamixel.driver import DynamixelBus
    from robot.dynamixel.latency import measure_latency, rig_latency_ms, write_latency
    from robot.rig import CALIBRATION_DIR, load_rig
    from robot.sim import simulated_rig

    rig = load_rig("arm-torso-4")
    sim = simulated_rig(rig)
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
