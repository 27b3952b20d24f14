"""A loop that falls behind never queues (robot/safety/loop.py): woken a period or more after a frame's
deadline, every frame source — a song on the clock (dense and profiled), a song on a shared timeline,
the live engine — writes the frame due now and counts the ones it passed over; the next frame waits for
its own deadline again. On a fake clock: the verdicts do not depend on this machine's load."""

import numpy as np
import pytest
from midi_dancer.robot.deadlines import DeadlineClock
from midi_dancer.robot.perform.following import TimelineFollower
from midi_dancer.robot.perform.performer import SongOnClock
from midi_dancer.robot.perform.profiled import ProfileCommand
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.safety import PerformanceReport, frames_behind
from midi_dancer.robot.timing.timeline import SharedStart

RIG = load_rig("arm-torso-4")
DT = 1.0 / RIG.control_hz
JOINTS = len(RIG.joints)


@pytest.fixture
def fake_clock(monkeypatch):
    """A DeadlineClock on fake time: sleeping advances it; `busy(s)` makes the machine lose s seconds."""
    import midi_dancer.robot.deadlines as deadlines

    now = {"s": 0.0}
    monkeypatch.setattr(deadlines.time, "sleep", lambda s: now.__setitem__("s", now["s"] + max(s, 1e-5)))
    clock = DeadlineClock(0.0, lambda: now["s"])
    clock.busy = lambda s: now.__setitem__("s", now["s"] + s)
    return clock


def test_frames_behind_counts_whole_periods_only():
    assert [frames_behind(late, 0.02) for late in (0.0, 0.019, 0.02, 0.059, 0.1)] == [0, 0, 1, 2, 5]


def song_frames(count: int = 200) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(count) * DT
    return times, np.repeat(np.arange(count)[:, None], JOINTS, axis=1) + 2048


def test_a_song_on_the_clock_writes_the_frame_due_now_after_falling_behind(fake_clock):
    report = PerformanceReport("dense")
    source = SongOnClock(RIG, report, song_frames(), fake_clock, 0.0, False, 4.0)
    assert [source.next_frame().song_s for _ in range(3)] == pytest.approx([0.0, DT, 2 * DT])
    fake_clock.busy(5.5 * DT)  # the machine took 110 ms from the loop
    frame = source.next_frame()
    due = fake_clock.elapsed()
    assert frame.song_s == pytest.approx(np.floor(due / DT + 1e-9) * DT)  # the latest frame already due
    assert report.dropped_frames == round(frame.song_s / DT) - 3 >= 4
    assert frame.goal_ticks[0] == 2048 + round(frame.song_s / DT)
    before = fake_clock.now()
    following = source.next_frame()  # the next one waits for its own deadline: nothing is queued
    assert following.song_s == pytest.approx(frame.song_s + DT)
    assert fake_clock.now() >= following.song_s - 1e-9 and fake_clock.now() > before


def test_on_time_nothing_is_dropped(fake_clock):
    report = PerformanceReport("dense")
    source = SongOnClock(RIG, report, song_frames(50), fake_clock, 0.0, False, 1.0)
    written = []
    while not isinstance(frame := source.next_frame(), str):
        fake_clock.busy(0.9 * DT)  # late, but by less than a period: every frame is written, in order
        written.append(frame.song_s)
    assert frame == "end of song" and report.dropped_frames == 0 and len(written) == 50


def test_profiled_commands_passed_over_are_dropped_for_the_one_due_now(fake_clock):
    report = PerformanceReport("profiled")
    times = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    commands = [ProfileCommand(t, np.zeros(JOINTS), np.full(JOINTS, 100), np.full(JOINTS, 2048 + i))
                for i, t in enumerate(times)]
    source = SongOnClock(RIG, report, (times, commands), fake_clock, 0.0, True, 0.6)
    assert source.next_frame().goal_ticks[0] == 2048
    fake_clock.busy(0.35)  # commands at 0.1, 0.2 and 0.3 are all due
    frame = source.next_frame()
    assert frame.goal_ticks[0] == 2048 + 3 and frame.profile is not None and report.dropped_frames == 2


def test_a_song_on_a_timeline_jumps_to_the_present_within_the_speed_limits(fake_clock):
    report = PerformanceReport("dense")
    times, frames = song_frames()
    timeline = SharedStart(1)
    source = TimelineFollower(RIG, report, times, frames, timeline, fake_clock, 0.0)
    source.start(None, 0.0)
    first = None
    for k in range(200):
        frame = source.next_frame()
        if frame.song_s is not None:
            first = k
            break
    assert first is not None
    fake_clock.busy(6.2 * DT)
    previous = frame
    frame = source.next_frame()
    periods = frame.grid_index - previous.grid_index
    assert periods == 6 and report.dropped_frames == 5  # 5.2 periods late: five passed over
    assert frame.song_s == pytest.approx(timeline.song_time(fake_clock.start + frame.grid_index * DT), abs=1e-9)
    # the step it takes covers the periods passed (the plan moves one tick a period here: no joint is held)
    assert np.all(frame.goal_ticks - previous.goal_ticks == periods)


def live_goals(clock, busy_at: int | None) -> tuple[list, object]:
    """Live frames for 40 loop turns of a short phrase on `clock` (the machine losing 5.5 periods before
    turn `busy_at`): the frames written, and the report."""
    import mido
    from midi_dancer.robot.live.engine import LiveEngine, LiveOptions
    from midi_dancer.robot.live.runner import LiveFrames, LiveReport
    from midi_dancer.robot.midi.inbox import ScriptedInbox

    engine = LiveEngine(RIG, options=LiveOptions(bpm=120.0))
    engine.start(engine.rest, 0.0)
    notes = [(0.05 + 0.25 * i, mido.Message("note_on", note=72 + (i % 5) * 2, velocity=100)) for i in range(8)]
    inbox = ScriptedInbox(notes, now=clock.now)
    inbox.begin(clock.start)
    report = LiveReport(PerformanceReport("live"))
    source = LiveFrames(engine, inbox, clock, 0.0, None, report)
    written = []
    for k in range(40):
        if k == busy_at:
            clock.busy(5.5 * DT)
        frame = source.next_frame()
        source.written(frame)
        written.append(frame)
    return written, report


def test_the_live_engine_steps_through_the_frames_it_does_not_write(fake_clock, monkeypatch):
    on_time, _ = live_goals(fake_clock, None)
    fake_clock.start = fake_clock.now() + 1.0  # a second session, on the same fake time
    late, report = live_goals(fake_clock, 20)
    grids = [f.grid_index for f in late]
    assert report.performance.dropped_frames == 4 and grids[20] == 24 and grids[21] == 25
    assert np.all(np.diff(grids[:20]) == 1) and np.all(np.diff(grids[20:]) == 1)
    # the engine stepped through the four unwritten frames: each frame written is the one an on-time loop
    # writes at that moment (its limiter and plan kept pace)
    reference = {f.grid_index: np.asarray(f.goal_ticks) for f in on_time}
    for frame in late:
        if frame.grid_index in reference:
            assert np.array_equal(np.asarray(frame.goal_ticks), reference[frame.grid_index]), frame.grid_index
    assert report.reflect_ms and all(ms >= 0 for ms in report.reflect_ms)
