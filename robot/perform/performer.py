"""Performing a song: the planned trajectory streamed on deadlines — every frame (dense), or the servos'
own profiles between the plan's keys (profiled) — with the music beside it, under the safety room's
rules (`robot.safety.safe_show`: safe start, limit-checked writes, telemetry, safe stop, report).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..bus.driver import BusError, DynamixelBus
from ..deadlines import DeadlineClock
from ..dynamixel.control_table import WATCHDOG_MAX, WATCHDOG_UNIT_S
from ..midi.player import MidiPlayer
from ..rig import Rig
from ..rig.feedforward import compensated_frames
from ..rig.trajectory import JointTrajectory, interpolate_frame
from ..safety import (
    END_OF_SONG,
    Frame,
    PerformanceReport,
    SafetyOptions,
    StopRequest,
    frames_behind,
    record_timing,
    run_frames,
    safe_show,
    stop_reason,
)
from ..timing.timeline import Timeline
from .following import TimelineFollower
from .profiled import MAX_PIECE_S, profile_commands


@dataclass(frozen=True)
class PerformOptions:
    """How a song is performed (`streaming`, latency compensation, the music's offset) and watched
    (`safety`)."""

    streaming: str = "dense"  # or "profiled"
    latency_compensation: bool = True
    audio_offset_s: float = 0.0
    safety: SafetyOptions = field(default_factory=SafetyOptions)


def perform(
    bus: DynamixelBus,
    trajectory: JointTrajectory,
    key_times_s: np.ndarray,
    options: PerformOptions = PerformOptions(),
    stop: threading.Event | None = None,
    music: MidiPlayer | None = None,
    progress: Callable[[float, PerformanceReport], None] | None = None,
    now: Callable[[], float] = time.monotonic,
    timeline: Timeline | None = None,
    from_s: float = 0.0,
) -> PerformanceReport:
    """Perform a trajectory on an open bus; returns the report (raises PerformanceStopped, with the
    report of the part performed, on a safety stop). With a `timeline` (robot/timing/timeline.py: several
    rigs starting together, or an Ableton Link session) the song starts and runs on it — dense frames
    only — and the robot holds its start pose until then; `from_s`: the song time it starts at (a bar)."""
    rig = bus.rig
    stop = stop if stop is not None else StopRequest()
    report = PerformanceReport(options.streaming)
    if list(trajectory.names) != [j.name for j in rig.joints]:
        raise BusError("the trajectory's joints do not match the rig's (retarget for this rig)")
    latency = rig.latency_ms / 1000.0 if options.latency_compensation else 0.0
    profiled = options.streaming == "profiled"
    if timeline is not None and profiled:
        raise BusError("a song on a shared timeline streams dense frames (profiles are timed at the song's tempo)")
    frames, compensation = compensated_frames(rig, trajectory, profiled, options.latency_compensation)
    report.compensation = compensation.name
    schedule = command_schedule(trajectory, frames, key_times_s, profiled, 1.0 / rig.control_hz)
    watchdog = None
    if profiled:  # commands come at most MAX_PIECE_S apart
        watchdog = min(WATCHDOG_MAX, int(np.ceil(MAX_PIECE_S / WATCHDOG_UNIT_S)) + 10)
    clock = DeadlineClock(now(), now)  # (restarted when the servos are ready: `Guard.ramp_to`)
    try:
        with safe_show(bus, report, options.safety, stop, music, profiled, watchdog, now) as guard:
            first = frames[0] if timeline is None else interpolate_frame(trajectory.times_s, frames, from_s)
            if guard.ramp_to(first, clock):
                report.performance_start = clock.start + report.start_ramp_s
                if timeline is None:
                    source = SongOnClock(rig, report, schedule, clock, latency, profiled, float(trajectory.times_s[-1]))
                else:
                    source = TimelineFollower(rig, report, trajectory.times_s, frames, timeline, clock, latency, from_s,
                                              compensation.leads_s)
                source.start(music, options.audio_offset_s)
                run_frames(guard, source, clock, progress)
                if timeline is None and report.ended == END_OF_SONG:
                    report.duration_s = clock.elapsed() - report.start_ramp_s
            else:
                report.ended = f"{stop_reason(stop)} during the start ramp"
    finally:
        record_timing(report, clock)
    return report


def command_schedule(trajectory: JointTrajectory, frames: np.ndarray, key_times_s: np.ndarray,
                     profiled: bool, period_s: float) -> tuple[np.ndarray, Sequence[Any]]:
    """(trajectory times s, what to write at each) in order: every frame, or the profiled commands
    (planned here, before the watchdog is armed; at most one a control period `period_s`)."""
    if profiled:
        commands = profile_commands(trajectory.times_s, frames, key_times_s, period_s=period_s)
        return np.array([c.t_s for c in commands]), commands
    return np.asarray(trajectory.times_s, dtype=np.float64), frames


class SongOnClock:
    """The frame source (robot/safety/loop.py) of a song on the machine's clock: each scheduled item — a
    dense frame, or a profiled command — at its deadline (trajectory time after the start ramp,
    `latency_s` early); after the last profiled command, its profile runs out before the song ends. Woken
    a period or more late, it writes the item due now and drops those it passed over."""

    def __init__(self, rig: Rig, report: PerformanceReport, schedule: tuple[np.ndarray, Sequence[Any]],
                 clock: DeadlineClock, latency_s: float, profiled: bool, end_s: float) -> None:
        (self.times_s, self.items), self.report, self.clock = schedule, report, clock
        self.latency_s, self.profiled, self.end_s = latency_s, profiled, end_s
        self.dt = 1.0 / rig.control_hz
        self.offset_s = report.start_ramp_s  # trajectory time 0 on the clock
        self.next_index = 0

    def start(self, music: MidiPlayer | None, audio_offset_s: float) -> None:
        """The robot is at the first frame: the music starts, heard on time."""
        if music is not None:
            music.clock = DeadlineClock(self.clock.start, self.clock.now)
            music.offset_s = self.offset_s + audio_offset_s - music.latency_s
            music.start()
        self.clock.lateness.clear()

    def next_frame(self) -> Frame | str:
        n = self.next_index
        if n >= len(self.times_s):
            if self.profiled:  # the last command's profile runs to the song's end
                self.clock.wait_until(self.offset_s + self.end_s)
            return END_OF_SONG
        late = self.clock.wait_until(float(self.times_s[n]) + self.offset_s - self.latency_s)
        if frames_behind(late, self.dt):  # the latest item already due, not the ones missed
            due = self.clock.elapsed() - self.offset_s + self.latency_s
            latest = int(np.searchsorted(self.times_s, due, side="right")) - 1
            if latest > n:
                self.report.dropped_frames += latest - n
                n = latest
        self.next_index = n + 1
        t, what = float(self.times_s[n]), self.items[n]
        grid = int(round(t / self.dt))
        if self.profiled:
            return Frame(what.goal_ticks, grid, self.offset_s, t, (what.accel_ms, what.move_ms))
        return Frame(what, grid, self.offset_s, t)

    def written(self, frame: Frame) -> None:
        pass
