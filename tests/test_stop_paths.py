"""Every way a show can be ended from outside stops the robot safely (issue "The robot is safe on every
path"): each ending signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) in each phase — before the show (imports,
planning), start-up (the simulator starting, the port, verify, configure), the start ramp, the song and
the ramp to rest — checked in the simulator's 1 kHz record: torque, where the robot ended, its fastest
joint. Before: SIGHUP and SIGQUIT killed the controller with torque on at a mid-song pose; a Ctrl-C in
start-up ran the whole start ramp and back; a slow start-up made the ramp burst at full speed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.sim.record import load_recording

pytestmark = [pytest.mark.realtime,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and ptys: Linux")]

RIG = load_rig("arm-torso-4")
SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP, "SIGQUIT": signal.SIGQUIT}
COMMAND = Path(sys.executable).parent / "midi-dancer"  # the console script, as a user runs it
SPEED_MARGIN = 1.3  # the fastest a joint may go in the record, over its rig speed limit (the servo's own overshoot)


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


class Run:
    """`midi-dancer perform --sim` in a process of its own, its stderr read line by line as it comes."""

    def __init__(self, tmp_path: Path, *extra: str) -> None:
        self.report, self.record = tmp_path / "report.json", tmp_path / "record.npz"
        command = [str(COMMAND)] if COMMAND.exists() else [sys.executable, "-m", "midi_dancer.robot.cli"]
        self.proc = subprocess.Popen(
            [*command, "perform", "--sim", "--rig", "arm-torso-4", "--no-music", "--quiet", "--report",
             str(self.report), "--record", str(self.record), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.started_at: float | None = None  # when the "→ … (simulated)" line came (the bus is open)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            if "(simulated)" in line and self.started_at is None:
                self.started_at = time.monotonic()
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, condition, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline and self.proc.poll() is None, self.lines
            time.sleep(0.002)

    def send(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def handles_signals(self) -> bool:
        """The process has installed its handlers (the kernel's SigCgt mask has every ending signal:
        Python's own start-up catches only SIGINT) — however long the interpreter took to start on a busy
        machine."""
        try:
            status = Path(f"/proc/{self.proc.pid}/status").read_text()
        except OSError:
            return False
        caught = next((int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:")), 0)
        return all(caught >> (sig - 1) & 1 for sig in SIGNALS.values())

    def end(self) -> int:
        code = self.proc.wait(timeout=90)
        self._reader.join(timeout=5)
        return code


def fastest_dps(record: dict) -> np.ndarray:
    """Each joint's fastest speed in the record (deg/s), over 20 ms steps."""
    t, ticks = record["t_s"], record["position_ticks"].astype(float)
    step = max(1, int(round(0.02 / np.median(np.diff(t)))))
    speed = np.abs(np.diff(ticks[::step], axis=0)) * 360 / 4096 / np.diff(t[::step])[:, None]
    return speed.max(axis=0)


def degrees_from_rest(ticks: np.ndarray) -> np.ndarray:
    return np.abs(ticks - RIG.rest_ticks()) * 360 / 4096


def check_record(run: Run, moved: bool) -> dict:
    record = load_recording(run.record)
    limits = np.array([j.max_velocity_dps for j in RIG.joints])
    assert np.all(fastest_dps(record) <= limits * SPEED_MARGIN), (fastest_dps(record), limits)
    assert not record["torque"][-1].any()  # torque off on every servo at the end
    if not moved:  # stopped before the robot moved: it never did
        travel = np.abs(record["position_ticks"] - record["position_ticks"][0]).max() * 360 / 4096
        assert travel < 1.0
    return record


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_during_imports_is_one_line_and_its_exit_code(tmp_path, name):
    # The command's modules take over half a second to import: before, Ctrl-C there was a traceback
    # and SIGTERM a silent exit 143.
    run = Run(tmp_path)
    run.wait_for(run.handles_signals)  # (a fixed sleep lost the race to the interpreter's start on a busy machine)
    run.send(SIGNALS[name])
    assert run.end() == 128 + SIGNALS[name], run.lines
    assert run.lines == ["midi-dancer: interrupted"], run.lines


PLANNING_SLOWLY = """
import sys, time
from midi_dancer.robot.stop_signals import interrupt_on_signals
interrupt_on_signals()
import midi_dancer.robot.show.parts as perform
real = perform.plan_song
def slow(*args, **kwargs):
    print("planning", file=sys.stderr, flush=True)
    time.sleep(5)
    return real(*args, **kwargs)
perform.plan_song = slow
from midi_dancer.robot.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_while_planning_is_one_line_and_its_exit_code(tmp_path, name):
    # Before: SIGTERM during planning was a silent exit 143; an output half written stayed.
    proc = subprocess.Popen([sys.executable, "-c", PLANNING_SLOWLY, "perform", "--sim", "--rig", "arm-torso-4",
                             "--no-music", "--quiet", "--report", str(tmp_path / "r.json")],
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr.readline().strip() == "planning"
    assert not children(proc.pid)
    proc.send_signal(SIGNALS[name])
    err = proc.communicate(timeout=60)[1].strip().splitlines()
    assert proc.returncode == 128 + SIGNALS[name], err
    assert len(err) == 1 and err[0].startswith("midi-dancer: stopped ("), err
    assert not (tmp_path / "r.json").exists() and not children(proc.pid)


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_in_start_up_leaves_the_robot_where_it_stands(tmp_path, name):
    # As soon as the simulator's process exists (the port, verify and configure still to come).
    run = Run(tmp_path)
    run.wait_for(lambda: children(run.proc.pid))
    run.send(SIGNALS[name])
    code = run.end()
    report = json.loads(run.report.read_text())
    assert code == 0, run.lines
    assert report["ended"].endswith("before the robot moved") and report["frames"] == 0, report["ended"]
    check_record(run, moved=False)


def signalled(tmp_path: Path, sig: int, after_s: float, again_s: float | None = None) -> tuple[int, dict, Run]:
    """A show sent `sig` `after_s` after its bus opened (and again `again_s` later): its exit code and report."""
    run = Run(tmp_path)
    run.wait_for(lambda: run.started_at is not None)
    time.sleep(after_s)
    run.send(sig)
    if again_s is not None:
        time.sleep(again_s)
        run.send(sig)
    code = run.end()
    return code, json.loads(run.report.read_text()), run


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_in_the_start_ramp_ramps_back_to_rest(tmp_path, name):
    code, report, run = signalled(tmp_path, SIGNALS[name], 0.4)
    assert code == 0, run.lines
    assert "during the start ramp" in report["ended"] or "before the robot moved" in report["ended"], report["ended"]
    record = check_record(run, moved=True)
    assert degrees_from_rest(record["position_ticks"][-1]).max() < 5.0


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_mid_song_ramps_to_rest_with_its_line_and_report(tmp_path, name):
    code, report, run = signalled(tmp_path, SIGNALS[name], 3.5)
    assert code == 0, run.lines
    assert report["ended"].startswith("stopped (") and report["frames"] > 50, report["ended"]
    if name in ("SIGHUP", "SIGQUIT"):
        assert name in report["ended"]
    assert any(line.startswith("performed ") for line in run.lines + [run.proc.stdout.read()])
    record = check_record(run, moved=True)
    assert degrees_from_rest(record["position_ticks"][-1]).max() < 5.0


@pytest.mark.parametrize("name", SIGNALS)
def test_a_second_signal_in_the_ramp_to_rest_turns_torque_off_where_the_robot_is(tmp_path, name):
    code, report, run = signalled(tmp_path, SIGNALS[name], 3.5, again_s=0.3)
    assert code == 3, run.lines
    assert "stopped again during the ramp to rest" in report["ended"]
    check_record(run, moved=True)


def test_a_slow_start_up_does_not_make_the_start_ramp_fast(tmp_path):
    # A lossy bus slows configure with retries (the audit: 142–171°/s on the elbows in 2 of 3 seeds, and a
    # 1-s controller stall gave 342°/s). The ramp's clock now starts when the servos are ready.
    run = Run(tmp_path, "--faults", "drop=0.1,seed=2")
    run.wait_for(lambda: run.started_at is not None)
    time.sleep(2.5)
    run.send(signal.SIGINT)
    run.end()
    check_record(run, moved=True)


def test_the_simulator_outlives_a_signal_to_the_whole_process_group(tmp_path):
    # A closed terminal sends SIGHUP to every process of its group: the simulator must keep serving while
    # the controller ramps the robot to rest.
    run = Run(tmp_path)
    run.wait_for(lambda: run.started_at is not None)
    time.sleep(3.0)
    for pid in [run.proc.pid, *children(run.proc.pid)]:
        os.kill(pid, signal.SIGHUP)
    assert run.end() == 0, run.lines
    record = check_record(run, moved=True)
    assert degrees_from_rest(record["position_ticks"][-1]).max() < 5.0


def test_live_stops_safely_on_sighup(tmp_path):
    # live and stage share the stop: before, SIGHUP killed both with torque on.
    report, record = tmp_path / "live.json", tmp_path / "live.npz"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "live", "--sim", "--rig", "arm-torso-4",
                             "--from-file", "--quiet", "--duration", "60", "--report", str(report), "--record",
                             str(record)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = ""
    while "Ctrl-C stops" not in line:
        line = proc.stderr.readline()
        assert line, "live ended before it started"
    time.sleep(3.0)
    proc.send_signal(signal.SIGHUP)
    proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert json.loads(report.read_text())["ended"].startswith("stopped (SIGHUP")
    rec = load_recording(record)
    assert not rec["torque"][-1].any() and degrees_from_rest(rec["position_ticks"][-1]).max() < 5.0


def test_stage_ends_safely_on_sighup():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "stage", "--sim", "--no-music", "--rig",
                             "arm-torso-4", "--osc-port", str(port), "--for", "60"], stderr=subprocess.PIPE, text=True)
    assert "listening for OSC" in proc.stderr.readline()
    proc.send_signal(signal.SIGHUP)
    proc.communicate(timeout=60)
    assert proc.returncode == 0  # before: killed by the signal (-1)


def test_a_signal_while_the_handlers_go_in_is_one_line(monkeypatch, capsys):
    # Each handler raises as soon as it is in: a Ctrl-C between two of them (or during the parent-death
    # request after them) was a traceback — the race the test above found on a busy machine.
    import midi_dancer.robot.cli as cli

    def interrupted() -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "interrupt_on_signals", interrupted)
    assert cli.console() == 128 + signal.SIGINT
    assert capsys.readouterr().err == "midi-dancer: interrupted\n"
