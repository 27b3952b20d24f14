"""The show watches what it cannot command (issue "The robot is safe on every path"): replies matched to
their request, a joint that stops following, torque switched off behind its back, the port shared with
another program, a fault plan naming a servo that is not there."""

from __future__ import annotations

import itertools
import sys

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PortHandler
from midi_dancer.robot.bus.driver import DynamixelBus
from midi_dancer.robot.bus.reads import PING_REPLY_BYTES, SHOW_READS, WRITE_REPLY_BYTES, reply_lengths_are_distinct
from midi_dancer.robot.perform import PerformanceStopped, perform
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.safety.supervision import FollowingWatch
from midi_dancer.robot.sim import PtyServer, parse_faults, simulated_bus

from tests.test_perform import RIG, setup

LED = 65  # the LED: a register anyone may write
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")


# Replies ----------------------------------------------------------------------------------------------
def test_no_two_reads_of_a_show_get_replies_of_one_length():
    lengths = [b.length for b in SHOW_READS] + [PING_REPLY_BYTES, WRITE_REPLY_BYTES]
    assert reply_lengths_are_distinct() and len(set(lengths)) == len(lengths)


def truth(server, block) -> dict[int, bytes]:
    return {sid: bytes(s.memory[block.address: block.address + block.length]) for sid, s in server.sim.bus.servos.items()}


@pytest.mark.parametrize("first,then", list(itertools.permutations(SHOW_READS, 2)))
def test_a_late_reply_of_one_item_is_never_read_as_another(first, then):
    # Every reply is held back until the next instruction: each read first sees the reply the one before
    # it asked for. Before: the Bus Watchdog (10 = 0x0A) read as Hardware Error Status was "motor encoder
    # error" (torque cut during the start ramp, 3 of 4 runs with --faults late=0.05,seed=1).
    server = PtyServer(simulated_bus(RIG, faults=parse_faults("late=1.0"))).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    try:
        bus.arm_watchdog(10)
        for servo in server.sim.bus.servos.values():
            servo.set("led", 1)
        bus.read_block_all(first)
        got = bus.read_block_all(then)
        assert got == truth(server, then)
    finally:
        bus.close()
        server.stop()


def test_a_write_or_a_ping_never_takes_a_late_reads_reply():
    server = PtyServer(simulated_bus(RIG, faults=parse_faults("late=1.0"))).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    joint = RIG.joints[0]
    try:
        for block in SHOW_READS:
            bus.read_block_all(block)  # its reply comes with the next instruction: the write's
            result, error = bus.retried(bus.packets.write1ByteTxRx, joint.servo_id, LED, 1)
            assert result == COMM_SUCCESS and error == 0
            number, result, _ = bus.retried(bus.packets.ping, joint.servo_id)
            assert result == COMM_SUCCESS and number == joint.model.model_number
    finally:
        bus.close()
        server.stop()


@pytest.mark.realtime
def test_a_show_with_late_replies_is_not_a_hardware_error():
    plan, trajectory, recorder, server, bus, keys = setup(faults="late=0.05,seed=1")
    try:
        report = perform(bus, trajectory, keys)
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of song" and report.frames > 0


# Following and torque ------------------------------------------------------------------------------------
def test_the_following_watch_allows_a_lagging_joint_and_stops_a_stuck_one():
    rig = load_rig("arm-torso-4")
    watch = FollowingWatch(rig, bound_deg=20.0, time_s=0.5)
    goals = np.array(rig.rest_ticks())
    for k in range(100):  # a sweep at 90°/s read 40 ms behind its goals: healthy
        t = k * 0.02
        goal = goals + round(k * 0.02 * 90 * 4096 / 360)
        watch.commanded(t, goal)
        watch.check(t, goal - round(0.04 * 90 * 4096 / 360))
    assert watch.worst_deg < 5.0  # (the first read, before a goal it lags behind: 3.6°)
    stuck = goal.copy()
    with pytest.raises(PerformanceStopped, match=r"trails its goals by \d+° for 0\.\d s: limp, blocked"):
        for k in range(100, 200):
            t = k * 0.02
            watch.commanded(t, goals + round(k * 0.02 * 90 * 4096 / 360))
            watch.check(t, stuck)
    # window 0.3 s + 20° at 90°/s + 0.5 s beyond the bound: stopped 1.06 s after the joint stuck
    assert 0.5 <= t - 100 * 0.02 <= 1.2


@pytest.mark.realtime
@pytest.mark.parametrize("fault,message", [
    ("limp=2@2,limp=3@2,limp=4@2", r"torque is off mid-show"),
    ("block=2@1.5", r"servo 2 \(\w+\) trails its goals"),
])
def test_a_limp_or_blocked_joint_stops_the_show_soon(fault, message):
    # Before: torque switched off on 3 servos by another program went unnoticed; a joint trailed the plan
    # by up to 76.5° for 11 s and the song played to its end.
    plan, trajectory, recorder, server, bus, keys = setup(faults=fault)
    try:
        with pytest.raises(PerformanceStopped, match=message) as stopped:
            perform(bus, trajectory, keys)
    finally:
        bus.close()
        server.stop()
    report = stopped.value.report
    assert report.ended.startswith("safety stop") and report.duration_s < 3.0, report.duration_s
    assert not any(s.torque for s in server.sim.bus.servos.values())


# The port ---------------------------------------------------------------------------------------------
def test_the_port_is_held_exclusively_by_the_kernel_as_well_as_the_lock():
    server = PtyServer(simulated_bus(RIG)).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    try:
        assert bus.port.held_exclusively()
        import os
        if os.geteuid() != 0:  # root may open an exclusive terminal: only others are refused
            other = PortHandler(server.path)
            assert not other.openPort()
    finally:
        bus.close()
        server.stop()


def test_a_fault_plan_naming_a_servo_the_rig_lacks_is_refused(capsys):
    from midi_dancer.robot.cli import main

    assert main(["perform", "--sim", "--rig", "arm-torso-4", "--no-music", "--faults", "silent=99@1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("midi-dancer: error: --faults: servo 99 is not on the rig arm-torso-4")


@pytest.mark.realtime
def test_a_joint_blocked_near_the_end_is_caught_in_the_ramp_to_rest():
    # A joint stuck where the song asks little of it is not 20° off its goals; the ramp to rest then
    # asks it to move, and a blocked arm there is a stop too (before: "ended 104° from its rest pose").
    plan, trajectory, recorder, server, bus, keys = setup(faults="block=3@3.8")
    try:
        with pytest.raises(PerformanceStopped, match=r"servo 3 \(r_elbow\) trails its goals") as stopped:
            perform(bus, trajectory, keys)
    finally:
        bus.close()
        server.stop()
    assert stopped.value.report.ended.startswith("safety stop: servo 3 (r_elbow) trails its goals")
    assert not any(s.torque for s in server.sim.bus.servos.values())


# The last write's guard -----------------------------------------------------------------------------------
def test_no_goal_asks_more_than_the_speed_limit_from_where_the_servo_is():
    # Before: an overdue start ramp wrote its frames back to back (an elbow at 342°/s, 4.75× the ramp's
    # limit), and nothing at the last write bounded a goal's step.
    from midi_dancer.robot.bus.driver import SPEED_GUARD_MARGIN

    server = PtyServer(simulated_bus(RIG)).start()
    bus = DynamixelBus.open(RIG, port_name=server.path)
    try:
        bus.configure(profiled=False)
        start = bus.present_ticks()
        bus.write_goals(start, hold=True)
        joint = RIG.joints[2]
        most = joint.max_velocity_dps * bus.frame_s * SPEED_GUARD_MARGIN * 4096 / 360 + 1
        far = start.copy()
        far[2] = start[2] + 1000
        bus.write_goals(far)  # a jump: held to one frame's worth
        first = bus.last_goal[2] - start[2]
        assert 0 < first <= most and bus.speed_guarded_writes == 1
        bus.write_goals(far)  # at once again, the last frame's profile not run out: less still
        second = bus.last_goal[2] - start[2] - first
        assert 0 <= second < first
        import time
        time.sleep(2 * bus.frame_s)
        before = int(bus.last_goal[2])
        bus.write_goals(far)  # on time: a whole frame's worth again
        assert int(bus.last_goal[2]) - before == pytest.approx(first, abs=1)
        assert bus.last_goal[0] == start[0]  # the other joints were not moved
    finally:
        bus.close()
        server.stop()
