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
