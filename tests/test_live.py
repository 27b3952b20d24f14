"""Live mode: the engine through a song on a fake clock (limits, continuity, beat grid), floods, silence,
the loop on the simulated bus with a scripted input (end, port loss), the CLI, and JACK end to end."""

import json
import os
import subprocess
import sys
import threading
import time

import mido
import numpy as np
import pytest
from midi_dancer.planner.motion.online import MAX_WINDOW_NOTES
from midi_dancer.planner.music import song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.robot.bus.driver import DynamixelBus
from midi_dancer.robot.live.engine import LiveEngine, LiveOptions
from midi_dancer.robot.live.runner import run_live
from midi_dancer.robot.midi.inbox import ScriptedInbox
from midi_dancer.robot.midi.schedule import midi_schedule, schedule_with_clock
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.rig.feedforward import Compensation
from midi_dancer.robot.sim import PtyServer, Recorder, simulated_bus

from tests.helpers import PolledJackInput, note_events, pty_only
from tests.test_perform import check_never_outside_limits

RIG = load_rig("upper-body-8")


def demo_schedule(seconds: float = 20.0, clock: bool = True):
    schedule = schedule_with_clock(demo_midi()) if clock else midi_schedule(demo_midi())
    return [(t, m) for t, m in schedule if t < seconds]


def drive(engine: LiveEngine, schedule, seconds: float):
    """Feed each message at its time and take one frame per period (a fake clock: no sleeping)."""
    engine.start(engine.rest)
    times, positions, goals, i = [], [], [], 0
    for k in range(int(round(seconds / engine.dt))):
        t = k * engine.dt
        while i < len(schedule) and schedule[i][0] <= t:
            engine.feed(schedule[i][1], schedule[i][0])
            i += 1
        goals.append(engine.frame(t))
        times.append(t)
        positions.append(engine.position.copy())
    return np.array(times), np.array(positions), np.array(goals)


def check_feasible(engine: LiveEngine, positions: np.ndarray, goals: np.ndarray) -> None:
    limits, dt = engine.limits, engine.dt
    low, high = np.array([j.tick_limits() for j in engine.joints]).T
    assert np.all(goals >= low) and np.all(goals <= high)
    assert np.all(positions >= limits.low - 1e-9) and np.all(positions <= limits.high + 1e-9)
    step = np.diff(positions, axis=0)
    assert np.all(np.abs(step) <= limits.speed * dt + 1e-9)  # no jump, ever
    assert np.all(np.abs(np.diff(step, axis=0)) <= limits.acceleration * dt * dt + 1e-9)


def stops(times: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Times at which a joint holds still for an instant: a local minimum of its speed, below a fifth of
    its top speed (the waist steps from beat to beat and holds on each)."""
    v = np.abs(np.diff(angle))
    low = (v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:]) & (v[1:-1] < 0.2 * v.max())
    return times[1:-2][low]


@pytest.mark.parametrize("delay_s", [0.0, 0.5])
def test_a_clock_driven_song_moves_within_limits_and_sways_on_the_heard_beats(delay_s):
    engine = LiveEngine(RIG, options=LiveOptions(delay_s=delay_s))
    times, positions, goals = drive(engine, demo_schedule(20.0), 22.0)
    check_feasible(engine, positions, goals)
    assert engine.planner.beats.beat_map().source == "clock"
    # It dances: the right wrist's joints move a good deal while the music plays.
    arm = [k for k, j in enumerate(engine.joints) if j.role.startswith("right_")]
    assert np.degrees(np.ptp(positions[(times > 2) & (times < 18)][:, arm], axis=0)).max() > 15
    # The waist holds on the beats as the audience hears them (arrival + delay), within one period.
    waist = next(k for k, j in enumerate(engine.joints) if j.role == "waist_yaw")
    turns = stops(times, positions[:, waist])
    grid = song_from_midi(demo_midi()).grid.seconds
    heard = grid[(grid > 3) & (grid < 17)] + delay_s
    error = np.array([np.min(np.abs(turns - b)) for b in heard])
    assert np.mean(error <= engine.dt + 1e-9) >= 0.9, np.round(error, 3)


def test_react_mode_starts_toward_each_note_within_one_period():
    engine = LiveEngine(RIG, options=LiveOptions())
    drive(engine, demo_schedule(10.0), 11.0)
    reflect = np.array(engine.stats.reflect_s)
    assert len(reflect) == engine.stats.melody_notes > 5
    assert reflect.max() <= engine.dt + 1e-9


def live_frames(engine: LiveEngine, inbox, fake: dict, react: bool):
    """The live loop's frame source on a fake clock (session time 0 at 100 s), a typical replan 10 ms."""
    from midi_dancer.robot.deadlines import DeadlineClock
    from midi_dancer.robot.live.runner import LiveFrames, LiveReport
    from midi_dancer.robot.safety import PerformanceReport

    frames = LiveFrames(engine, inbox, DeadlineClock(100.0, lambda: fake["now"]), 0.0, None,
                        LiveReport(PerformanceReport("live")))
    frames.react = react
    return frames


def test_a_due_replan_is_done_between_frames_so_no_frame_waits_for_it(monkeypatch):
    # 18 ms before a frame whose periodic replan is due (no new notes), the loop replans at once; the
    # frame itself then plans nothing (before, every fifth frame replanned first and went out late).

    from midi_dancer.robot.live import runner

    engine = LiveEngine(RIG, options=LiveOptions(bpm=120.0))
    engine.start(engine.rest, 0.0)
    for k, note in enumerate((72, 74, 76)):
        engine.feed(mido.Message("note_on", note=note, velocity=100), 0.1 * k)
    engine.frame(0.2)
    t = 0.2 + engine.options.replan_s
    assert engine.replan_due(t) and not engine.waiting_arrivals
    fake = {"now": 100.0 + t - 0.018}
    monkeypatch.setattr(runner.time, "sleep", lambda s: fake.__setitem__("now", fake["now"] + s))
    inbox = ScriptedInbox([], now=lambda: fake["now"])
    inbox.begin(100.0)
    replans = len(engine.stats.replan_cpu_s)
    early = live_frames(engine, inbox, fake, react=True)._wait_feeding(100.0 + t, t)
    assert len(engine.stats.replan_cpu_s) == replans + 1 and not engine.replan_due(t)
    assert not early and fake["now"] >= 100.0 + t - runner.SPIN_S  # no new note: the frame waits its deadline
    engine.frame(t)
    assert len(engine.stats.replan_cpu_s) == replans + 1


def wait_for_a_note(monkeypatch, t: float, note_before_s: float, react: bool):
    """The loop's wait for the frame at session time t (on a fake clock, started `note_before_s` before its
    deadline), with a melody note arriving at once: (engine, the fake clock, what the wait returned)."""

    from midi_dancer.robot.live import runner

    engine = LiveEngine(RIG, options=LiveOptions(bpm=120.0))
    engine.start(engine.rest, 0.0)
    engine.frame(0.0)
    fake = {"now": 100.0 + t - note_before_s}
    monkeypatch.setattr(runner.time, "sleep", lambda s: fake.__setitem__("now", fake["now"] + s))
    note = mido.Message("note_on", note=72, velocity=100)
    inbox = ScriptedInbox([(t - note_before_s, note)], now=lambda: fake["now"])
    inbox.begin(100.0)
    early = live_frames(engine, inbox, fake, react)._wait_feeding(100.0 + t, t)
    return engine, fake, early


@pytest.mark.parametrize("react", [True, False])
def test_in_react_mode_a_new_note_is_planned_at_once_and_its_frame_goes_out_then(monkeypatch, react):
    # A note 15 ms before a frame's deadline: react mode plans it and ends the wait at once (the frame is
    # written now, not 15 ms later); delay mode, whose notes are planned ahead anyway, keeps the deadline.
    from midi_dancer.robot.live import runner

    engine, fake, early = wait_for_a_note(monkeypatch, t=0.04, note_before_s=0.015, react=react)
    t = 0.04
    assert early is react
    if react:
        assert fake["now"] == pytest.approx(100.0 + t - 0.015) and not engine.waiting_arrivals  # planned, now
        engine.frame(t)
        assert engine.reflected == [pytest.approx(t - 0.015)]  # the frame written then is the note's first
    else:
        assert fake["now"] >= 100.0 + t - runner.SPIN_S


def test_frames_written_early_never_run_ahead_of_the_clock(monkeypatch):
    # The frame before was itself written early (a note): this frame's deadline is 35 ms away, and a new
    # note comes at once. It is planned now, but the frame waits until it is at most a period (20 ms)
    # early — a flood of notes cannot write frames back to back (the motion faster than its limits).
    from midi_dancer.robot.live import runner

    t = 0.06
    engine, fake, early = wait_for_a_note(monkeypatch, t=t, note_before_s=0.035, react=True)
    assert early
    assert fake["now"] >= 100.0 + t - engine.dt - 1e-9 and fake["now"] <= 100.0 + t - engine.dt + runner.POLL_S
    assert not engine.waiting_arrivals and engine.notes_to_reflect  # planned at once, written a period early


def test_without_clock_the_tempo_comes_from_bpm_or_the_onsets():
    schedule = demo_schedule(12.0, clock=False)
    for options, source in ((LiveOptions(bpm=60.0), "bpm"), (LiveOptions(), "onsets")):
        engine = LiveEngine(RIG, options=options)
        _, positions, goals = drive(engine, schedule, 12.0)
        check_feasible(engine, positions, goals)
        beat_map = engine.planner.beats.beat_map()
        assert beat_map.source == source
        # The demo song is at 60 BPM; an estimate from onsets is folded into 80–160 BPM, so it reads 120
        # (an octave error every tempo estimator has: every other predicted beat is a real one).
        expected = 60.0 if source == "bpm" else 120.0
        assert beat_map.bpm == pytest.approx(expected, rel=0.05)
        beats = beat_map.beat_at(song_from_midi(demo_midi()).grid.seconds[2:12])
        assert np.abs(beats - np.round(beats)).max() < 0.1  # and the phase is on the song's beats


def on(note, t, channel=0, velocity=100):
    return (t, mido.Message("note_on", note=note, channel=channel, velocity=velocity))


def test_a_flood_of_notes_never_makes_a_joint_jump():
    schedule = demo_schedule(6.0)
    rng = np.random.default_rng(1)
    flood = [on(int(rng.integers(60, 100)), 3.0 + k * 0.00005) for k in range(200)]  # 200 notes in 10 ms
    spread = [on(int(rng.integers(60, 100)), 4.0 + k * 0.005) for k in range(400)]  # 200 notes per second
    engine = LiveEngine(RIG, options=LiveOptions())
    _, positions, goals = drive(engine, sorted(schedule + flood + spread, key=lambda x: x[0]), 8.0)
    check_feasible(engine, positions, goals)
    assert engine.stats.melody_notes > 600
    assert len(engine.planner.window_notes()) <= MAX_WINDOW_NOTES


def test_silence_returns_to_rest_smoothly_and_stuck_notes_end():
    schedule = [on(72 + (k % 5), 0.5 * k) for k in range(8)]  # no note-offs at all: every note sticks
    engine = LiveEngine(RIG, options=LiveOptions(bpm=120.0, idle_s=1.0))
    engine.planner.notes.stuck_s = 2.0
    times, positions, goals = drive(engine, schedule, 12.0)
    check_feasible(engine, positions, goals)
    moved = np.abs(positions - engine.rest).max(axis=1)
    assert moved[(times > 1) & (times < 4)].max() > np.radians(5)  # it danced
    assert moved[-1] < np.radians(0.5) and engine.idle  # and came back to rest
    assert not engine.planner.notes.sounding()


def simulated(rig=RIG):
    recorder = Recorder()
    server = PtyServer(simulated_bus(rig, recorder=recorder)).start()
    return recorder, server, DynamixelBus.open(rig, port_name=server.path)


@pty_only
def test_the_loop_dances_on_the_simulated_bus_and_ends_at_rest_with_torque_off():
    recorder, server, bus = simulated()
    try:
        report = run_live(bus, LiveEngine(RIG, options=LiveOptions(idle_s=1.0)), ScriptedInbox(demo_schedule(7.0)))
    finally:
        bus.close()
        server.stop()
    assert report.ended == "end of input" and report.performance.comm_errors == 0
    assert report.melody_notes > 3 and len(report.reflect_ms) == report.melody_notes
    check_never_outside_limits(recorder, RIG)
    assert not any(servo.torque for servo in server.sim.bus.servos.values())


@pty_only
def test_the_input_vanishing_stops_safely():
    recorder, server, bus = simulated()
    try:
        report = run_live(bus, LiveEngine(RIG), ScriptedInbox(demo_schedule(8.0), vanish_at_s=2.0))
    finally:
        bus.close()
        server.stop()
    assert report.ended == "the MIDI input disappeared"
    assert report.performance.duration_s < 3.0
    check_never_outside_limits(recorder, RIG)
    assert not any(servo.torque for servo in server.sim.bus.servos.values())


def wait_until_live(proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Read the command's stderr until its `live: …` line: the input is open and Ctrl-C is handled."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if line.startswith("live: ") or not line:
            return
    raise AssertionError("live did not start")


def cli(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "live", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.parametrize("args, message", [
    ((), "give --midi-in NAME"),
    (("--split", "H9", "--from-file"), "--split 'H9'"),
    (("--delay", "-5", "--from-file"), "--delay: -5 is not a number in 0…10000 ms"),
    (("--from-file", "missing.mid"), "missing.mid: no such file"),
    (("--record", "x.npz", "--from-file"), "--faults and --record need --sim"),
    (("--physics", "--from-file"), "--physics needs --sim"),
    (("--sim", "--variant", "2", "--from-file"), "--variant needs --physics"),
])
def test_user_errors_are_one_line(args, message):
    run = cli("--sim", *args) if "--record" not in args and "--physics" not in args else cli(*args)
    assert run.returncode == 2
    assert message in run.stderr and len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_a_missing_midi_input_is_one_line():
    run = cli("--sim", "--midi-in", "no such keyboard", "--midi-thru", "no such synth")
    assert run.returncode == 2
    assert ("no MIDI system available" in run.stderr or "no MIDI input named 'no such keyboard'" in run.stderr)
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr  # alsa-lib's own line is silenced


@pty_only
def test_the_cli_rehearses_a_file_played_in(tmp_path):
    report = tmp_path / "live.json"
    run = cli("--sim", "--from-file", "--duration", "3", "--delay", "300", "--quiet", "--report", str(report))
    assert run.returncode == 0, run.stderr
    data = json.loads(report.read_text())
    assert data["ended"] == "time is up (--duration)" and data["melody_notes"] > 0 and data["comm_errors"] == 0


@pty_only
def test_jack_a_daw_plays_clock_and_notes_into_a_port_and_the_robot_follows(jack_server, tmp_path):
    backend = mido.Backend("mido.backends.rtmidi/UNIX_JACK")
    try:
        daw = backend.open_output("dancer-daw", virtual=True)
    except Exception as exc:  # noqa: BLE001 - rtmidi raises its own error types
        pytest.skip(f"cannot open a JACK MIDI port here ({exc})")
    synth = PolledJackInput("dancer-synth")
    source = next(n for n in backend.get_input_names() if "dancer-daw" in n)
    thru = next(n for n in backend.get_output_names() if "dancer-synth" in n)
    report = tmp_path / "live.json"
    env = {**os.environ, "MIDO_BACKEND": "mido.backends.rtmidi/UNIX_JACK"}
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "live", "--sim", "--midi-in", source,
                             "--midi-thru", thru, "--delay", "300", "--duration", "12", "--quiet",
                             "--report", str(report)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    played = []

    def play():
        start = time.monotonic()
        for t, message in demo_schedule(8.0):
            delay = start + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            daw.send(message)
            played.append((time.monotonic(), message))

    wait_until_live(proc)  # the input is open: what comes now is queued until the loop takes it
    player = threading.Thread(target=play)
    player.start()
    out, err = proc.communicate(timeout=120)
    player.join()
    daw.close()
    synth.close()
    heard = synth.received
    assert proc.returncode == 0, err + (report.read_text() if report.exists() else "")
    # The synth got every note, in order, each at least the delay after the DAW sent it.
    notes = [(t, m) for t, m in played if m.type in ("note_on", "note_off")]
    got = [(t, m) for t, m in heard if m.type in ("note_on", "note_off")]
    assert note_events([m for _, m in got]) == note_events([m for _, m in notes])
    assert all(arrived - sent >= 0.25 for (arrived, _), (sent, _) in zip(got, notes, strict=True))
    data = json.loads(report.read_text())
    assert data["melody_notes"] >= 5 and data["replans"] > 10
    # A read times out after ~34 ms: a comm error is allowed only where the simulator itself was starved
    # of CPU that long (it knows its stalls and reports them) — a busy machine, not the bus.
    assert data["comm_errors"] == 0 or data["sim_stalls"]["max_ms"] >= 20.0, data
    assert data["beat_source"] == "clock" and data["bpm"] == pytest.approx(60.0, rel=0.05)
    assert data["reflect_p50_ms"] is not None  # every note reached a write (its latency is a benchmark figure)


class CollectingPort:
    def __init__(self):
        self.sent, self.resets = [], 0

    def send(self, message):
        self.sent.append((time.monotonic(), message))

    def reset(self):
        self.resets += 1


def test_midi_thru_forwards_in_order_after_the_delay_and_silences_the_synth_at_the_end():
    from midi_dancer.robot.midi.inbox import DelayedThru

    port = CollectingPort()
    thru = DelayedThru(port, delay_s=0.3)
    sent_at = time.monotonic()
    notes = [mido.Message("note_on", note=60 + k, velocity=90) for k in range(5)]
    for message in notes:
        thru.send(message, sent_at)
    assert port.sent == []  # nothing before its time
    time.sleep(0.8)
    thru.close()
    assert [m for _, m in port.sent] == notes
    assert all(t >= sent_at + 0.3 for t, _ in port.sent) and port.resets == 1
    direct = CollectingPort()
    DelayedThru(direct, delay_s=0.0).send(notes[0], time.monotonic())
    assert [m for _, m in direct.sent] == notes[:1]  # react mode: forwarded at once


@pty_only
def test_ctrl_c_goes_back_to_rest_and_turns_torque_off(tmp_path):
    import signal

    from midi_dancer.robot.sim import load_recording

    record, report = tmp_path / "rec.npz", tmp_path / "live.json"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "live", "--sim", "--from-file", "--quiet",
                             "--record", str(record), "--report", str(report)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_until_live(proc)
    time.sleep(5.0)  # dancing by now (the ramp to rest takes about a second)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert json.loads(report.read_text())["ended"] == "stopped (Ctrl-C / SIGTERM)"
    rec = load_recording(record)
    assert not rec["torque"][-1].any()
    rest = RIG.rest_ticks()
    assert np.allclose(rec["goal_ticks"][-1], rest, atol=2)


def test_a_long_show_keeps_the_planning_window_short():
    schedule = []
    for k in range(400):  # 100 s of eighth notes at 120 BPM, with drums (sorted below)
        t = 0.25 * k
        schedule += [on(67 + (k * 5) % 12, t), (t + 0.2, mido.Message("note_off", note=67 + (k * 5) % 12))]
        if k % 2 == 0:
            schedule.append(on(36 if k % 4 == 0 else 38, t, channel=9))
    schedule.sort(key=lambda item: item[0])
    engine = LiveEngine(RIG, options=LiveOptions(delay_s=0.5))
    longest = 0
    engine.start(engine.rest)
    i = 0
    for k in range(int(101 / engine.dt)):
        t = k * engine.dt
        while i < len(schedule) and schedule[i][0] <= t:
            engine.feed(schedule[i][1], schedule[i][0])
            i += 1
        engine.frame(t)
        longest = max(longest, len(engine.planner.window_notes()))
    assert engine.stats.melody_notes == 400
    assert 8 < longest <= 48, longest  # a few segments, not the whole show



def one_joint_shaped(shape) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """The demo played into two engines, one with `shape(engine, k)` applied to its joint k
    (r_shoulder_roll): (k, the plain engine's positions, its goals, the shaped engine's goals). The
    planning state stays on the plan, every goal within its limits, and the other joints are as plain."""
    options = LiveOptions(delay_s=1.0)
    plain, shaped = LiveEngine(RIG, options=options), LiveEngine(RIG, options=options)
    roll = [j.name for j in RIG.joints].index("r_shoulder_roll")
    shape(shaped, roll)
    schedule = demo_schedule(8.0)
    _, before, plain_goals = drive(plain, schedule, 8.0)
    _, after, goals = drive(shaped, schedule, 8.0)
    assert np.array_equal(after, before)
    low, high = np.array([j.tick_limits() for j in RIG.joints]).T
    assert np.all(goals >= low) and np.all(goals <= high)
    others = [k for k in range(len(RIG.joints)) if k != roll]
    assert np.array_equal(goals[:, others], plain_goals[:, others])
    return roll, before, plain_goals, goals


def only(k: int, value: float) -> np.ndarray:
    return np.array([value if n == k else 0.0 for n in range(len(RIG.joints))])


def test_a_joints_goals_go_its_friction_offset_further_the_way_it_moves():
    roll, before, plain_goals, goals = one_joint_shaped(
        lambda engine, k: engine.compensate(Compensation("lag", "friction", np.zeros(len(RIG.joints)), only(k, 1.5))))
    joint = RIG.joints[roll]
    speed = np.degrees(np.gradient(joint.from_ticks(plain_goals[:, roll]), 1 / RIG.control_hz))
    moved = (goals[:, roll] - plain_goals[:, roll]) * joint.direction * 360 / 4096  # degrees
    fast = np.abs(speed) > 10
    still = np.r_[False, np.diff(before[:, roll]) == 0]  # the engine's own step is zero (not known at frame 0)
    off = np.abs(moved[fast] - 1.5 * np.sign(speed[fast]))
    assert fast.sum() > 20 and np.mean(off <= 0.09) > 0.95  # within a tick (0.088°), where it moves fast
    assert np.abs(moved).max() <= 1.5 + 0.09  # never more than the offset
    assert still.sum() > 20 and np.all(moved[still] == 0)  # at rest nothing is added


def test_each_joints_goals_lead_by_its_tracking_lag():
    """With a lead, a joint's goals follow its own plan that much ahead (within every limit); the plan
    itself, and every other joint, are as without it."""
    roll, _, plain_goals, goals = one_joint_shaped(
        lambda engine, k: engine.compensate(Compensation("lag", "lag", only(k, 0.06), np.zeros(len(RIG.joints)))))
    moving = np.abs(np.diff(plain_goals[:, roll])) > 0
    assert moving.sum() > 50
    error = [np.abs(goals[: len(goals) - n, roll] - plain_goals[n:, roll]).mean() for n in range(8)]
    assert int(np.argmin(error)) in (2, 3)  # 60 ms at 50 Hz (the limiter rounds the corners a little)
