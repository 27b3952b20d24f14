"""Streaming a song on a timeline that is not the machine's own (robot/timing/timeline.py): several rigs
started together, or an Ableton Link session whose tempo may change mid-song.

The loop runs on the control grid of the wall clock — one dense frame a period, whatever the tempo, so
the bus's load does not change with it — and each frame is the plan's at the song time the timeline
gives for that frame's moment (`latency_s` ahead), linear between planned frames. Until the song starts
the start pose is held (written every period: the Bus Watchdog stays fed). A session faster than the
song asks each joint to move faster than planned: no step is ever larger than the joint's speed limit
allows in a period (the robot then trails the plan, and the report counts those frames). Woken a
period or more late, it writes the frame due now (the steps allowed for the periods passed) and drops
the ones it missed.
"""

from __future__ import annotations

import numpy as np

from ..deadlines import DeadlineClock
from ..dynamixel.models import degrees_to_ticks
from ..midi.player import MidiPlayer
from ..rig import Rig
from ..rig.trajectory import interpolate_frame
from ..safety import END_OF_SONG, Frame, PerformanceReport, frames_behind
from ..timing.timeline import Timeline, TimelineClock

RATE_PROBE_S = 0.1  # the song's rate against the wall clock is read over this long ahead


class TimelineFollower:
    """The frame source (robot/safety/loop.py) of a song on `timeline`: the start pose (the frame at song
    time `from_s`) until the timeline's song starts there, then one frame a period at the timeline's song
    time until the song's end or the timeline ending it (a Link session stopped). `frames` (ticks, k × J)
    at `times_s`; `leads_s`: how far ahead in song time each joint's frames were compensated
    (robot/rig/feedforward.py `Compensation.leads_s`), kept in wall time when the song runs faster or slower than
    written — each joint is sampled (rate − 1) × its lead further on."""

    def __init__(self, rig: Rig, report: PerformanceReport, times_s: np.ndarray, frames: np.ndarray,
                 timeline: Timeline, clock: DeadlineClock, latency_s: float, from_s: float = 0.0,
                 leads_s: np.ndarray | None = None) -> None:
        self.report, self.timeline, self.clock = report, timeline, clock
        self.times_s, self.frames, self.latency_s, self.from_s = times_s, frames, latency_s, from_s
        self.leads_s = np.zeros(frames.shape[1]) if leads_s is None else np.asarray(leads_s)
        self.dt = 1.0 / rig.control_hz
        self.max_step = np.array([degrees_to_ticks(j.max_velocity_dps * self.dt) for j in rig.joints])
        self.offset_s = report.start_ramp_s  # the loop's grid starts after the start ramp
        self.hold = interpolate_frame(times_s, frames, from_s)
        self.position = self.hold
        self.end_s = float(times_s[-1])
        self.song_offset_s: float | None = None  # song time 0 on the clock, once the song has started
        self.last_grid = -1  # the grid index (control periods after the start ramp) of the frame last given

    def start(self, music: MidiPlayer | None, audio_offset_s: float) -> None:
        """The robot is at the start pose: the timeline may start; the music plays on its song time."""
        self.timeline.ready(self.clock.now())
        if music is not None:
            music.clock = TimelineClock(self.timeline, music.latency_s - audio_offset_s, self.clock.now)
            music.offset_s = 0.0
            music.start()
        self.clock.lateness.clear()

    def next_frame(self) -> Frame | str:
        why = self.timeline.ended_by()
        if why is not None:
            return why
        grid = self.last_grid + 1
        behind = frames_behind(self.clock.wait_until(self.offset_s + grid * self.dt), self.dt)
        if behind:  # woken late: the frame due now, not the ones missed
            self.report.dropped_frames += behind
            grid += behind
        periods, self.last_grid = grid - self.last_grid, grid
        due = self.clock.start + self.offset_s + grid * self.dt + self.latency_s
        song_s = self.timeline.song_time(due)
        if song_s is not None and song_s > self.end_s:
            return END_OF_SONG
        playing = song_s is not None and song_s >= self.from_s
        if playing:
            rate = (self.timeline.song_time(due + RATE_PROBE_S) - song_s) / RATE_PROBE_S  # song s per wall s
            goal = interpolate_frame(self.times_s, self.frames, song_s + (rate - 1.0) * self.leads_s)
        else:
            goal = self.hold
        step = np.clip(goal - self.position, -self.max_step * periods, self.max_step * periods)
        if np.any(step != goal - self.position):
            self.report.speed_limited_frames += 1
        self.position = np.rint(self.position + step).astype(np.int64)
        if not playing:
            return Frame(self.position, grid, self.offset_s, None)
        if self.song_offset_s is None:  # the telemetry's times from here on are song seconds
            self.report.performance_start = self.timeline.wall_time(0.0) or self.clock.now()
            self.song_offset_s = self.report.performance_start - self.clock.start
        return Frame(self.position, grid, self.song_offset_s, song_s)

    def written(self, frame: Frame) -> None:
        pass
