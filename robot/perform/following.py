"""Streaming a song on a timeline that is not the machine's own (robot/stage/timeline.py): several rigs
started together, or an Ableton Link session whose tempo may change mid-song.

The loop runs on the control grid of the wall clock — one dense frame a period, whatever the tempo, so
the bus's load does not change with it — and each frame is the plan's at the song time the timeline
gives for that frame's moment (`latency_s` ahead), linear between planned frames. Until the song starts
the start pose is held (written every period: the Bus Watchdog stays fed). A session faster than the
song asks each joint to move faster than planned: no step is ever larger than the joint's speed limit
allows in a period (the robot then trails the plan, and the report counts those frames).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..deadlines import DeadlineClock
from ..dynamixel.models import degrees_to_ticks
from ..midi.player import MidiPlayer
from ..safety import END_OF_SONG, PerformanceReport, Show, stop_reason
from ..stage.timeline import Timeline, TimelineClock, interpolate_frame

RATE_PROBE_S = 0.1  # the song's rate against the wall clock is read over this long ahead


def follow_timeline(show: Show, times_s: np.ndarray, frames: np.ndarray, timeline: Timeline, audio_offset_s: float,
                    music: MidiPlayer | None, progress: Callable[[float, PerformanceReport], None] | None,
                    clock: DeadlineClock, latency_s: float, from_s: float = 0.0,
                    leads_s: np.ndarray | None = None) -> None:
    """Hold the start pose (the frame at song time `from_s`) until the timeline's song starts there, then
    one frame a period at the timeline's song time until the song's end, a stop request, or the timeline
    ending it (a Link session stopped). `leads_s`: how far ahead in song time each joint's frames were
    compensated (robot/feedforward.py `frame_leads_s`): kept in wall time when the song runs faster or
    slower than written — each joint is sampled (rate − 1) × its lead further on."""
    leads = np.zeros(frames.shape[1]) if leads_s is None else np.asarray(leads_s)
    report, stop, rig = show.report, show.stop, show.bus.rig
    dt = 1.0 / rig.control_hz
    max_step = np.array([degrees_to_ticks(j.max_velocity_dps * dt) for j in rig.joints])
    offset = report.start_ramp_s
    timeline.ready(clock.now())
    if music is not None:
        music.clock = TimelineClock(timeline, music.latency_s - audio_offset_s, clock.now)
        music.offset_s = 0.0
        music.start()
    clock.lateness.clear()
    hold = interpolate_frame(times_s, frames, from_s)
    position = hold
    end_s = float(times_s[-1])
    started = False
    k = 0
    while True:
        if stop.is_set():
            report.ended = stop_reason(stop)
            return
        why = timeline.ended_by()
        if why is not None:
            report.ended = why
            return
        clock.wait_until(offset + k * dt)
        due = clock.start + offset + k * dt + latency_s
        song_s = timeline.song_time(due)
        if song_s is not None and song_s > end_s:
            report.ended = END_OF_SONG
            return
        playing = song_s is not None and song_s >= from_s
        if playing:
            rate = (timeline.song_time(due + RATE_PROBE_S) - song_s) / RATE_PROBE_S  # song s per wall s
            goal = interpolate_frame(times_s, frames, song_s + (rate - 1.0) * leads)
        else:
            goal = hold
        step = np.clip(goal - position, -max_step, max_step)
        if np.any(step != goal - position):
            report.speed_limited_frames += 1
        position = np.rint(position + step).astype(np.int64)
        show.write(position)
        if playing:
            if not started:  # the telemetry's times from here on are song seconds
                started = True
                report.performance_start = timeline.wall_time(0.0) or clock.now()
                offset_song = report.performance_start - clock.start
            report.frames += 1
            report.duration_s = song_s
            show.telemetry(k, clock, offset_song)
            if progress is not None:
                progress(song_s, report)
        else:
            show.telemetry(k, clock, offset)
        k += 1
