"""The simulated bus, driven by the real dynamixel-sdk over a pseudo-terminal."""

import contextlib
import math
import os
import sys
import time

import numpy as np
import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from midi_dancer.robot.dynamixel import protocol as p
from midi_dancer.robot.sim import LoopbackSerial, PtyServer, Recorder, SimulatedBus, load_recording, parse_faults
from midi_dancer.robot.sim.faults import FaultError
from midi_dancer.robot.sim.record import decode_instructions
from midi_dancer.robot.sim.servo import ticks_per_s, ticks_per_s2

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")

CHAIN = [(1, "XL430-W250", 2048.0), (2, "XM430-W350", 1000.0), (3, "XL330-M288", 3000.0)]
TORQUE, GOAL, PRESENT, LED, RDT, WATCHDOG = 64, 116, 132, 65, 9, 98


@pytest.fixture
def bus(request):
    """(sim, port, packet handler) of a fresh 3-servo chain at 1 Mbaud, served on a pty."""
    kwargs = getattr(request, "param", {})
    sim = SimulatedBus.from_servos(CHAIN, **kwargs)
    server = PtyServer(sim).start()
    port = PortHandler(server.path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield sim, port, PacketHandler(2.0)
    port.closePort()
    server.stop()


def wait_for(condition, timeout_s: float = 3.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


def test_crc_matches_the_emanual_example():
    assert p.build_packet(1, p.PING) == bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")


def test_stuffing_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(300):
        data = bytes(rng.integers(0, 256, 12, dtype=np.uint8)) + b"\xff\xff\xfd" + bytes(rng.integers(0, 256, 3, dtype=np.uint8))
        assert p.unstuff(p.stuff(data)) == data
        assert b"\xff\xff\xfd" not in p.stuff(data).replace(b"\xff\xff\xfd\xfd", b"")


def test_ping_read_and_models(bus):
    _, port, ph = bus
    assert [ph.ping(port, i)[0] for i in (1, 2, 3)] == [1060, 1020, 1200]
    assert ph.read4ByteTxRx(port, 2, PRESENT) == (1000, COMM_SUCCESS, 0)
    found, result = ph.broadcastPing(port)
    assert result == COMM_SUCCESS and sorted(found) == [1, 2, 3]
    assert ph.ping(port, 9)[1] == COMM_RX_TIMEOUT  # nobody there


def test_write_moves_the_servo_within_its_speed(bus):
    sim, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, TORQUE, 1) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, GOAL, 3000) == (COMM_SUCCESS, 0)
    assert wait_for(lambda: ph.read4ByteTxRx(port, 1, PRESENT)[0] == 3000)
    assert ph.read1ByteTxRx(port, 1, 122)[0] == 0  # no longer moving
    # The shaft never moved faster than the model's no-load speed.
    assert abs(sim.bus.servos[1].motor_velocity) <= ticks_per_s(1023)


@pytest.mark.parametrize("address, data, error", [
    (PRESENT, 100, p.ACCESS),  # read-only item
    (11, 4, p.ACCESS),  # EEPROM (Operating Mode) with torque on
    (LED, 7, p.DATA_RANGE),
    (GOAL, 5000, p.DATA_LIMIT),  # beyond Max Position Limit in position mode
])
def test_write_errors(bus, address, data, error):
    _, port, ph = bus
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    size = 4 if address in (PRESENT, GOAL) else 1
    write = ph.write4ByteTxRx if size == 4 else ph.write1ByteTxRx
    assert write(port, 1, address, data) == (COMM_SUCCESS, error)


def test_partial_item_write_is_a_data_length_error(bus):
    _, port, ph = bus
    assert ph.write2ByteTxRx(port, 1, GOAL, 100) == (COMM_SUCCESS, p.DATA_LENGTH)


def test_unknown_instruction_and_bad_crc(bus):
    sim, _, _ = bus
    replies = sim.receive(p.build_packet(1, 0x7F), 1.0)
    assert replies and replies[0][1][8] == p.INSTRUCTION_ERROR
    good = bytearray(p.build_packet(1, p.PING))
    good[-1] ^= 0xFF
    replies = sim.receive(bytes(good), 2.0)
    assert replies and replies[0][1][8] == p.CRC_ERROR


def test_stuffed_values_both_ways(bus):
    sim, port, ph = bus
    # Indirect Data 1–3 are plain bytes: write FF FF FD with a properly stuffed instruction...
    raw = p.build_packet(1, p.WRITE, bytes([224, 0, 0xFF, 0xFF, 0xFD]))
    assert b"\xff\xff\xfd\xfd" in raw
    replies = sim.receive(raw, sim.time_s)  # on the server's clock, so the wire is free again at once
    assert replies[0][1][8] == 0
    # ... and read them back through the SDK, which must unstuff the reply.
    data, result, error = ph.readTxRx(port, 1, 224, 3)
    assert (result, error, bytes(data)) == (COMM_SUCCESS, 0, b"\xff\xff\xfd")


def test_sync_write_sync_read_bulk_read(bus):
    sim, port, ph = bus
    for i in (1, 2, 3):
        ph.write1ByteTxRx(port, i, TORQUE, 1)
    writer = GroupSyncWrite(port, ph, GOAL, 4)
    for i, goal in ((1, 1500), (2, 1200), (3, 2500)):
        writer.addParam(i, list(goal.to_bytes(4, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupSyncRead(port, ph, GOAL, 4)
    for i in (1, 2, 3):
        reader.addParam(i)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert [reader.getData(i, GOAL, 4) for i in (1, 2, 3)] == [1500, 1200, 2500]
    assert reader.fastSyncRead() == COMM_SUCCESS
    assert [reader.getData(i, GOAL, 4) for i in (1, 2, 3)] == [1500, 1200, 2500]
    bulk = GroupBulkRead(port, ph)
    assert bulk.addParam(1, PRESENT, 4) and bulk.addParam(3, 146, 1)
    assert bulk.txRxPacket() == COMM_SUCCESS
    assert bulk.getData(3, 146, 1) == 25  # ambient temperature, °C
    bulk_write = GroupBulkWrite(port, ph)
    bulk_write.addParam(1, LED, 1, [1])
    bulk_write.addParam(2, GOAL, 4, list((900).to_bytes(4, "little")))
    assert bulk_write.txPacket() == COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 1, LED)[0] == 1 and ph.read4ByteTxRx(port, 2, GOAL)[0] == 900


def test_reg_write_action_reboot_factory_reset(bus):
    sim, port, ph = bus
    assert ph.regWriteTxRx(port, 1, LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, LED)[0] == 0 and ph.read1ByteTxRx(port, 1, 69)[0] == 1
    assert ph.action(port, 1) == COMM_SUCCESS
    assert wait_for(lambda: ph.read1ByteTxRx(port, 1, LED)[0] == 1)
    assert ph.action(port, 1) == COMM_SUCCESS  # nothing registered: the servo refuses (no reply to wait for)
    assert ph.write1ByteTxRx(port, 2, RDT, 0) == (COMM_SUCCESS, 0)
    assert ph.reboot(port, 1) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, LED)[0] == 0  # RAM back to defaults
    assert ph.factoryReset(port, 2, 0x02) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 2, RDT)[0] == 250 and ph.ping(port, 2)[0] == 1020  # ID kept


def test_changing_an_id(bus):
    _, port, ph = bus
    assert ph.write1ByteTxRx(port, 3, 7, 9) == (COMM_SUCCESS, 0)
    assert ph.ping(port, 9)[0] == 1200 and ph.ping(port, 3)[1] == COMM_RX_TIMEOUT


def test_status_return_level(bus):
    _, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, 68, 1) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, LED, 1)[0] == COMM_RX_TIMEOUT  # no status for writes now
    assert ph.read1ByteTxRx(port, 1, LED) == (1, COMM_SUCCESS, 0)  # reads still answered


def test_bus_watchdog(bus):
    sim, port, ph = bus
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    assert ph.write1ByteTxRx(port, 1, WATCHDOG, 5) == (COMM_SUCCESS, 0)  # 100 ms
    sim.advance(sim.time_s + 0.2)  # 200 ms without a packet to this servo
    assert ph.read1ByteTxRx(port, 1, WATCHDOG)[0] == 0xFF
    assert ph.write4ByteTxRx(port, 1, GOAL, 2100) == (COMM_SUCCESS, p.DATA_RANGE)
    assert ph.read4ByteTxRx(port, 1, 112)[0] == 0  # Profile Velocity cleared
    assert ph.write1ByteTxRx(port, 1, WATCHDOG, 0) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, GOAL, 2100) == (COMM_SUCCESS, 0)


@pytest.mark.parametrize("controller_speaks", [True, False])
def test_a_stalled_simulator_does_not_trip_the_watchdog_of_a_controller_that_spoke(controller_speaks):
    # The simulator's thread is held for 300 ms (as a busy machine or the interpreter lock would); a
    # goal the controller wrote meanwhile counts from the stall's start, so a 100 ms watchdog holds —
    # but it still trips when the controller really said nothing.
    with watchdog_armed() as (sim, server, port, ph):
        with sim.lock:
            time.sleep(0.05)
            if controller_speaks:
                ph.write4ByteTxOnly(port, 1, GOAL, 2100)
            time.sleep(0.25)
        time.sleep(0.02)
        assert (ph.read1ByteTxRx(port, 1, WATCHDOG)[0] == 0xFF) is not controller_speaks
        assert max(server.stalls, default=0.0) >= (0.25 if controller_speaks else 0.0)


@pytest.mark.parametrize("bus", [{"faults": parse_faults("overload=2@0.0")}], indirect=True)
def test_overload_shuts_down_with_the_alert_bit(bus):
    sim, port, ph = bus
    sim.advance(0.01)
    value, result, error = ph.read1ByteTxRx(port, 2, 70)
    assert result == COMM_SUCCESS and value == 0x20 and error & p.ALERT
    assert ph.read1ByteTxRx(port, 2, TORQUE)[0] == 0
    assert ph.write1ByteTxRx(port, 2, TORQUE, 1)[1] & 0x7F == p.RESULT_FAIL  # until a reboot
    ph.reboot(port, 2)
    assert ph.read1ByteTxRx(port, 2, 70) == (0, COMM_SUCCESS, 0)


@pytest.mark.parametrize("bus", [{"faults": parse_faults("silent=3@0.0,drop=0,corrupt=0")}], indirect=True)
def test_a_silent_servo_does_not_answer(bus):
    _, port, ph = bus
    assert ph.ping(port, 1)[1] == COMM_SUCCESS and ph.ping(port, 3)[1] == COMM_RX_TIMEOUT


@pytest.mark.parametrize("bus", [{"faults": parse_faults("corrupt=1.0,seed=1")}], indirect=True)
def test_corrupted_replies_are_caught_by_the_sdk(bus):
    _, port, ph = bus
    assert ph.ping(port, 1)[1] in (COMM_RX_CORRUPT, COMM_RX_TIMEOUT)


def test_fault_plan_errors():
    with pytest.raises(FaultError, match="unknown fault 'melt'"):
        parse_faults("melt=1@2")
    with pytest.raises(FaultError, match="probability"):
        parse_faults("drop=2")
    plan = parse_faults("sag=4@2.0:6.5,overheat=1@3")
    assert plan.sag == {4: (2.0, 6.5)} and plan.overheat == {1: 3.0}


def test_wire_time_and_return_delay():
    sim = SimulatedBus.from_servos(CHAIN[:1], baud=57600)
    ping = p.build_packet(1, p.PING)
    (ready, reply), = sim.receive(ping, 0.0)
    expected = (len(ping) + len(reply)) * 10 / 57600 + 250 * 2e-6
    assert ready == pytest.approx(expected)
    quick = SimulatedBus.from_servos(CHAIN[:1], baud=57600, wire_time=False)
    assert quick.receive(ping, 0.0)[0][0] == 0.0


def test_servos_at_another_baud_rate_do_not_hear():
    sim = SimulatedBus.from_servos(CHAIN[:1], baud=57600)
    sim.client_baud = 1_000_000
    assert sim.receive(p.build_packet(1, p.PING), 0.0) == []


def _run_profile(sim, goal, seconds):
    servo = sim.bus.servos[1]
    sim.receive(p.build_packet(1, p.WRITE, bytes([GOAL, 0]) + int(goal).to_bytes(4, "little")), sim.time_s)
    times, traj = [], []
    for _ in range(int(seconds / 0.001)):
        sim.advance(sim.time_s + 0.001)
        times.append(sim.time_s)
        traj.append(servo.traj)
    return np.array(times), np.array(traj), servo


def _profile_sim(pv, pa, drive_mode=0):
    sim = SimulatedBus.from_servos([(1, "XL430-W250", 0.0)], wire_time=False)
    for address, value in ((10, drive_mode), (TORQUE, 1)):
        sim.receive(p.build_packet(1, p.WRITE, bytes([address, 0, value])), 0.0)
    for address, value in ((108, pa), (112, pv)):
        sim.receive(p.build_packet(1, p.WRITE, bytes([address, 0]) + value.to_bytes(4, "little")), 0.0)
    return sim


def test_velocity_based_trapezoid_matches_the_emanual():
    pv, pa, distance = 100, 50, 2000
    sim = _profile_sim(pv, pa)
    t, traj, servo = _run_profile(sim, distance, 2.0)
    v, a = ticks_per_s(pv), ticks_per_s2(pa)
    accel_s = 64 * pv / pa / 1000  # e-manual: t1 = 64·PV/PA ms
    assert v / a == pytest.approx(accel_s, rel=1e-3)
    total_s = accel_s + distance / v
    done = t[np.argmax(traj >= distance)] - t[0] + 0.001
    assert done == pytest.approx(total_s, abs=0.004)
    speed = np.diff(traj) / 0.001
    assert speed.max() == pytest.approx(v, rel=0.01)
    assert servo.get("moving_status") >> 4 == 0b11  # trapezoidal


def test_short_move_is_triangular():
    sim = _profile_sim(200, 20)
    t, traj, servo = _run_profile(sim, 200, 1.5)
    assert servo.profile_type == 0b10
    assert (np.diff(traj) / 0.001).max() < ticks_per_s(200)


def test_time_based_profile_takes_profile_velocity_milliseconds():
    sim = _profile_sim(800, 200, drive_mode=0x04)  # t3 = 800 ms, t1 = 200 ms
    t, traj, _ = _run_profile(sim, 1200, 1.2)
    done = t[np.argmax(traj >= 1200)] - t[0] + 0.001
    assert done == pytest.approx(0.8, abs=0.006)
    assert (np.diff(traj) / 0.001).max() == pytest.approx(1200 / 0.6, rel=0.01)  # Δ / (t3 − t1)


def test_new_goal_mid_move_keeps_the_velocity_continuous():
    sim = _profile_sim(100, 50)
    _, first, servo = _run_profile(sim, 3000, 0.5)
    speed_before = servo.traj_velocity
    _, second, _ = _run_profile(sim, 0, 0.01)
    assert abs(servo.traj_velocity - speed_before) <= ticks_per_s2(50) * 0.011


def test_recording_decodes_back(tmp_path):
    recorder = Recorder()
    sim = SimulatedBus.from_servos(CHAIN, recorder=recorder, wire_time=False)
    sent = [p.build_packet(1, p.WRITE, bytes([TORQUE, 0, 1])), p.build_packet(1, p.WRITE, bytes([GOAL, 0]) + (2400).to_bytes(4, "little")),
            p.build_packet(p.BROADCAST_ID, p.PING)]
    for k, packet in enumerate(sent):
        sim.receive(packet, 0.01 * k)
    sim.advance(0.5)
    path = recorder.save(tmp_path / "session.npz")
    data = load_recording(path)
    assert [pkt.raw for pkt in decode_instructions(data)] == sent
    assert list(data["ids"]) == [1, 2, 3] and len(data["t_s"]) == pytest.approx(500, abs=2)
    column = list(data["ids"]).index(1)
    assert data["position_ticks"][-1, column] == pytest.approx(2400, abs=1)
    assert math.isclose(np.diff(data["t_s"]).mean(), 0.001, rel_tol=1e-6)


def test_in_process_port_for_platforms_without_ptys():
    sim = SimulatedBus.from_servos(CHAIN)
    port = PortHandler("in-process")
    LoopbackSerial(sim).attach(port)
    ph = PacketHandler(2.0)
    assert ph.ping(port, 2)[0] == 1020
    assert ph.read4ByteTxRx(port, 3, PRESENT) == (3000, COMM_SUCCESS, 0)


def test_inter_byte_gap_drops_a_packet():
    parser = p.PacketParser()
    packet = p.build_packet(1, p.PING)
    assert parser.feed(packet[:5], 0.0) == []
    assert parser.feed(packet[5:], 0.010) == []  # 10 ms gap: dropped
    assert parser.dropped_for_gap == 1
    assert len(parser.feed(packet, 0.011)) == 1


def test_pty_path_is_a_terminal(bus):
    sim, port, _ = bus
    assert os.path.exists(port.getPortName())


@pytest.mark.parametrize("bus", [{"faults": parse_faults("drop=1.0")}], indirect=True)
def test_dropped_replies_time_out(bus):
    _, port, ph = bus
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT


@pytest.mark.parametrize("bus", [{"faults": parse_faults("overheat=1@0.0,sag=3@0.0:2.0")}], indirect=True)
def test_overheating_and_voltage_sag(bus):
    sim, port, ph = bus
    sim.advance(0.01)
    assert ph.read1ByteTxRx(port, 1, 70)[0] & 0x04 and ph.read1ByteTxRx(port, 1, 146)[0] >= 72
    value, _, error = ph.read1ByteTxRx(port, 3, 70)
    assert value & 0x01 and error & p.ALERT  # input voltage error: alert, but not in the Shutdown mask
    assert ph.read2ByteTxRx(port, 3, 144)[0] == 30  # 5.0 V − 2.0 V, in 0.1 V
    assert ph.write1ByteTxRx(port, 3, TORQUE, 1) == (COMM_SUCCESS, p.ALERT)


def test_temperature_rises_with_effort():
    sim = SimulatedBus.from_servos([(1, "XL430-W250", 1000.0)], wire_time=False)
    sim.receive(p.build_packet(1, p.WRITE, bytes([TORQUE, 0, 1])), 0.0)
    servo = sim.bus.servos[1]
    for k in range(40):  # back and forth as fast as it goes
        goal = 3000 if k % 2 == 0 else 1000
        sim.receive(p.build_packet(1, p.WRITE, bytes([GOAL, 0]) + goal.to_bytes(4, "little")), sim.time_s)
        sim.advance(sim.time_s + 0.5)
    assert servo.temperature > 26.0 and servo.get("present_temperature") >= 26


def test_sim_command_serves_the_rig_to_the_sdk(tmp_path):
    import subprocess

    record = tmp_path / "session.npz"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "sim", "--rig", "arm-torso-4", "--duration", "3",
                             "--record", str(record)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        proc.stdout.readline()
        path = proc.stdout.readline().split("port: ")[1].strip()
        port = PortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        assert [ph.ping(port, i)[0] for i in (1, 2, 3, 4)] == [1060] * 4
        port.closePort()
    finally:
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "recorded" in out
    assert len(decode_instructions(load_recording(record))) >= 4


@pytest.mark.realtime
def test_sim_command_json_names_the_port_and_the_twin():
    import json
    import subprocess

    pytest.importorskip("mujoco")
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "sim", "--rig", "arm-torso-4", "--duration",
                             "3", "--json", "--physics"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        served = json.loads(proc.stdout.readline())
        assert served["model"] == "physics" and [s["id"] for s in served["servos"]] == [1, 2, 3, 4]
        port = PortHandler(served["port"])
        assert port.openPort() and port.setBaudRate(1_000_000)
        assert PacketHandler(2.0).ping(port, 1)[0] == 1060
        port.closePort()
    finally:
        proc.communicate(timeout=10)
    assert proc.returncode == 0


def test_sim_command_bad_faults(capsys):
    from midi_dancer.robot.cli import main

    assert main(["sim", "--faults", "melt=3"]) == 2
    assert "unknown fault 'melt'" in capsys.readouterr().err


def test_fast_bulk_read_and_clear_by_raw_packets():
    sim = SimulatedBus.from_servos(CHAIN, wire_time=False)
    params = bytes([1]) + PRESENT.to_bytes(2, "little") + (4).to_bytes(2, "little") + bytes([3, 146, 0, 1, 0])
    (_, reply), = sim.receive(p.build_packet(p.BROADCAST_ID, p.FAST_BULK_READ, params), 0.0)
    assert reply[4] == p.BROADCAST_ID and reply[7] == p.STATUS
    # ERR ID DATA CRC per servo; the last CRC is the packet's CRC.
    assert reply[8:10] == bytes([0, 1]) and int.from_bytes(reply[10:14], "little") == 2048
    assert reply[16:18] == bytes([0, 3]) and reply[18] == 25
    assert p.crc16(reply[:-2]) == int.from_bytes(reply[-2:], "little")
    assert p.crc16(reply[:14]) == int.from_bytes(reply[14:16], "little")
    clear = p.build_packet(1, p.CLEAR, bytes([0x01, 0x44, 0x58, 0x4C, 0x22]))
    assert sim.receive(clear, 0.1)[0][1][8] == 0


def test_a_simulator_starved_while_answering_does_not_trip_the_watchdog_of_a_controller_that_kept_writing(
        monkeypatch):
    # The simulator's thread is held 300 ms just before it writes a reply (a busy machine), while the
    # controller goes on writing goals every 20 ms. Before: that stall was not seen (it was measured only
    # between two looks at an empty pty), the waiting goals were then handled as if they had come 300 ms
    # late, and a 100 ms watchdog tripped — a false "controller fell silent" (seen under load).
    import midi_dancer.robot.sim.server as server_module

    real_sleep_until = server_module._sleep_until
    held = {"once": False}

    def starved_sleep_until(deadline, clock):
        real_sleep_until(deadline, clock)
        if held["once"]:
            held["once"] = False
            time.sleep(0.3)

    monkeypatch.setattr(server_module, "_sleep_until", starved_sleep_until)
    server = keep_writing_goals(held, read_first=True)
    assert max(server.stalls, default=0.0) >= 0.25


def test_a_controller_waiting_for_a_late_reply_is_not_silent(monkeypatch):
    # The simulator reads a request, then is starved 300 ms before it answers; the controller's port
    # waits for that reply (the simulator's heartbeat says it was starved: not a silent servo) and the
    # next goal goes out as soon as it comes. Neither a failed read nor a tripped 100 ms watchdog.
    import midi_dancer.robot.sim.server as server_module
    from midi_dancer.robot.bus.port import BlockingPort

    real_sleep_until = server_module._sleep_until
    held = {"once": False}

    def starved_sleep_until(deadline, clock):
        if held["once"]:
            held["once"] = False
            time.sleep(0.3)
        real_sleep_until(deadline, clock)

    monkeypatch.setattr(server_module, "_sleep_until", starved_sleep_until)
    with watchdog_armed(BlockingPort) as (_, _, port, ph):
        held["once"] = True
        assert ph.read1ByteTxRx(port, 1, LED)[1] == COMM_SUCCESS  # answered 300 ms late, waited for
        assert port.starvation_excused_s > 0.2
        assert ph.write4ByteTxRx(port, 1, GOAL, 2100) == (COMM_SUCCESS, 0)  # accepted: not tripped
        assert ph.read1ByteTxRx(port, 1, WATCHDOG)[0] == 5


def test_a_simulator_starved_after_finding_the_pty_empty_does_not_trip_the_watchdog(monkeypatch):
    # The thread finds the pty empty, then is starved 300 ms before it steps its servos, while the
    # controller goes on writing. Before: the 300 ms were stepped as silence and a 100 ms watchdog tripped.
    import select as real_select

    import midi_dancer.robot.sim.server as server_module

    held = {"once": False}

    class StarvedSelect:
        @staticmethod
        def select(r, w, x, timeout=None):
            if held["once"] and timeout:
                held["once"] = False
                time.sleep(0.3)
                return [], [], []
            return real_select.select(r, w, x, timeout)

    monkeypatch.setattr(server_module, "select", StarvedSelect)
    keep_writing_goals(held, read_first=False)


def keep_writing_goals(held: dict, read_first: bool) -> PtyServer:
    """A 100 ms Bus Watchdog armed, `held["once"]` set (the stall), then (after a read, with `read_first`)
    300 ms of goals one every 20 ms: the watchdog must not trip. Returns the stopped server."""
    with watchdog_armed() as (_, server, port, ph):
        held["once"] = True
        if read_first:
            ph.read1ByteTxRx(port, 1, LED)  # its reply is held: this read times out
        for k in range(15):
            ph.write4ByteTxOnly(port, 1, GOAL, 2100 + k)
            time.sleep(0.02)
        time.sleep(0.05)
        assert wait_for(lambda: ph.read1ByteTxRx(port, 1, WATCHDOG)[1] == COMM_SUCCESS)
        assert ph.read1ByteTxRx(port, 1, WATCHDOG)[0] == 5  # not tripped
    return server


@contextlib.contextmanager
def watchdog_armed(port_class=PortHandler):
    """CHAIN served on a pty, servo 1 torque on with a 100 ms Bus Watchdog: (sim, server, port, handler);
    the port a `port_class` (the SDK's, or the driver's BlockingPort)."""
    sim = SimulatedBus.from_servos(CHAIN)
    server = PtyServer(sim).start()
    port = port_class(server.path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = PacketHandler(2.0)
    try:
        ph.write1ByteTxRx(port, 1, TORQUE, 1)
        assert ph.write1ByteTxRx(port, 1, WATCHDOG, 5) == (COMM_SUCCESS, 0)  # 100 ms
        yield sim, server, port, ph
    finally:
        port.closePort()
        server.stop()


def test_a_long_record_gives_the_garbage_collector_nothing_to_scan():
    # A list of tuples a millisecond made the simulator's full garbage collections take 35–55 ms in a
    # 24 s song (it was starved 3 times a dry run); the record keeps numpy blocks instead.
    import gc

    recorder = Recorder()
    sim = SimulatedBus.from_servos([(1, "XL430-W250", 2048.0), (2, "XL430-W250", 1024.0)], recorder=recorder)
    gc.collect()
    before = len(gc.get_objects())
    sim.advance(20.0)  # 20 000 samples
    gc.collect()
    samples = len(recorder.times)
    assert 19_990 <= samples <= 20_000
    assert len(gc.get_objects()) - before < 100
    arrays = recorder.arrays()
    assert arrays["position_ticks"].shape == (samples, 2) and arrays["torque"].dtype == bool
    assert arrays["position_ticks"][-1].tolist() == [2048.0, 1024.0]
