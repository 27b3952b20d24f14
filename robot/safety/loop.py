"""The one real-time loop every show runs: ask the frame source for the next frame (it waits for that
frame's deadline its own way), write it through the guard, let the source see it written, count it, read
telemetry and health at their cadence, report progress — until a stop request or the source says why the
show ends. Read → update → write, for any source, in the way ros2_control's controller manager runs every
controller:

- a song's dense frames or its profiled commands on the machine's clock (robot/perform/performer.py),
- a song followed on a shared timeline — several rigs, an Ableton Link session (robot/perform/following.py),
- the live engine's goals from MIDI in (robot/live/runner.py).

A source never queues: when the loop wakes a whole period or more after a frame's deadline (a busy
machine), the source gives the frame due now and counts the ones it passed over (`dropped_frames`) —
lateness never builds up into a motion that drifts behind the music.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..deadlines import DeadlineClock
from .guard import Guard, PerformanceReport
from .stops import stop_reason


@dataclass(frozen=True)
class Frame:
    """One write of the loop: `goal_ticks` (rig joint order) at grid index `grid_index` of the control
    rate (the telemetry and health cadence); `offset_s`: the show's time 0 on the loop's clock (the
    telemetry's times); `song_s`: the frame's time in the song (or the live session), None while the start
    pose is held (not counted as a performed frame); `profile`: (acceleration ms, move ms per joint) of a
    profiled command, whose every write is followed by telemetry and health reads."""

    goal_ticks: np.ndarray | Sequence[int]
    grid_index: int
    offset_s: float
    song_s: float | None
    profile: tuple[Sequence[int], Sequence[int]] | None = None


def frames_behind(late_s: float, period_s: float) -> int:
    """How many whole periods a loop that woke `late_s` (≥ 0) after a deadline has fallen behind (0: on
    time, or late by less than one period)."""
    return int(late_s // period_s)


class FrameSource(Protocol):
    """What the loop drives: frames in order, each returned when it is due."""

    def next_frame(self) -> Frame | str:
        """The next frame, returned at the moment it is to be written (having waited for its deadline),
        or why the show ends there (one of robot/safety/stops.py's endings)."""
        ...

    def written(self, frame: Frame) -> None:
        """After `frame` was written (e.g. when the notes it reflects reached the bus)."""
        ...


def run_frames(guard: Guard, source: FrameSource, clock: DeadlineClock,
               progress: Callable[[float, PerformanceReport], None] | None = None) -> None:
    """Drive `source` through `guard` on `clock` until a stop request or the source's end (the reason in
    the report's `ended`); `progress(song s, report)` after every song frame."""
    report, stop = guard.report, guard.stop
    clock.spin_s = guard.spin_s
    while True:
        if stop.is_set():
            report.ended = stop_reason(stop)
            return
        frame = source.next_frame()
        if isinstance(frame, str):
            report.ended = frame
            return
        guard.write(frame.goal_ticks, profile=frame.profile)
        source.written(frame)
        if frame.song_s is not None:
            report.frames += 1
            report.duration_s = frame.song_s
        guard.telemetry(frame.grid_index, clock, frame.offset_s, every_command=frame.profile is not None)
        if progress is not None and frame.song_s is not None:
            progress(frame.song_s, report)
