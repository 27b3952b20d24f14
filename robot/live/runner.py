"""The live loop: MIDI input → LiveEngine → one sync write per control period, safely.

In react mode a new melody note is planned the moment it arrives and the frame that reflects it is
written as soon as it is planned — before its deadline (never more than a period before: frames cannot
run ahead of the clock), or after it by the replan's time: a note waits for its replan (a few ms), not
for the next deadline too. Each frame is still written once; one written early ends its per-frame
profile early and the servo holds until the next frame (a pause of less than a period, as the motion
turns to the note).

The input is an `Inbox` (robot/midi/inbox.py: a MIDI port, or a schedule played in).
Safety is the safety room's (`robot.safety.safe_show`, as for perform): verify and configure, refuse a
servo outside its limits, ramp from the present pose to rest, Bus Watchdog armed, telemetry and health
checks, Ctrl-C → back to rest and torque off, any failure → torque off at once. The input port
vanishing ends every note and stops the same safe way; a flood is taken at most
`MAX_MESSAGES_PER_FRAME` (robot/midi/inbox.py) messages per period.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..bus.driver import DynamixelBus
from ..deadlines import DeadlineClock
from ..midi.inbox import Inbox
from ..rig.feedforward import compensation_for
from ..safety import (
    END_OF_INPUT,
    INPUT_GONE,
    STOPPED,
    TIME_UP,
    Frame,
    Guard,
    PerformanceReport,
    PerformanceStopped,
    SafetyOptions,
    StopRequest,
    frames_behind,
    record_timing,
    run_frames,
    safe_show,
)
from .engine import LiveEngine

POLL_S = 0.001  # between frames the loop looks at the input this often
SPIN_S = 0.002  # ... until this close to the deadline (then DeadlineClock takes over)
REPLAN_BUDGET_S = 0.010  # a replan between frames starts only if a typical one (the median of the recent
BUDGET_MARGIN = 1.5  # ones, with this margin) fits before the deadline


def _feed(engine: LiveEngine, inbox: Inbox, start: float) -> None:
    """What the inbox holds, into the engine, with arrival times in session seconds (since `start`)."""
    for message, arrival in inbox.take():
        engine.feed(message, arrival - start)


@dataclass
class LiveReport:
    performance: PerformanceReport
    ended: str = STOPPED
    notes: int = 0
    melody_notes: int = 0
    clocks: int = 0
    replans: int = 0
    reflect_ms: list[float] = field(default_factory=list)  # note-on arrival → its first Goal Position write
    reflected_at: list[tuple[float, float]] = field(default_factory=list)  # (note-on arrival, write returned), s
    replan_ms: list[float] = field(default_factory=list)  # how long each replan took
    bpm: float | None = None  # the tempo at the end, and where it came from (clock, bpm, onsets)
    beat_source: str | None = None

    def as_dict(self) -> dict:
        lat, replan = np.array(self.reflect_ms), np.array(self.replan_ms)
        return {**self.performance.as_dict(), "ended": self.ended, "notes": self.notes,
                "melody_notes": self.melody_notes, "clocks": self.clocks, "replans": self.replans,
                "bpm": round(self.bpm, 2) if self.bpm else None, "beat_source": self.beat_source,
                "reflect_p50_ms": round(float(np.percentile(lat, 50)), 2) if len(lat) else None,
                "reflect_p99_ms": round(float(np.percentile(lat, 99)), 2) if len(lat) else None,
                "replan_p50_ms": round(float(np.percentile(replan, 50)), 2) if len(replan) else None,
                "replan_p99_ms": round(float(np.percentile(replan, 99)), 2) if len(replan) else None}


def run_live(
    bus: DynamixelBus,
    engine: LiveEngine,
    inbox: Inbox,
    safety: SafetyOptions | None = None,
    latency_compensation: bool = True,
    stop: threading.Event | None = None,
    duration_s: float | None = None,
    status: Callable[[float, LiveEngine, LiveReport], None] | None = None,
    now: Callable[[], float] = time.monotonic,
) -> LiveReport:
    """Dance to the inbox until stopped (Ctrl-C), the input vanishes, `duration_s` passes or a script ends
    and the robot is back at rest; raises PerformanceStopped on a safety stop."""
    stop = stop if stop is not None else StopRequest()
    report = LiveReport(PerformanceReport("live"))
    try:
        with safe_show(bus, report.performance, safety or SafetyOptions(), stop, now=now) as guard:
            _run_session(guard, engine, inbox, latency_compensation, duration_s, status, now, report)
    except PerformanceStopped as exc:
        report.ended = report.performance.ended
        _summarise(report, engine)
        exc.report = report
        raise
    _summarise(report, engine)
    return report


def _run_session(guard: Guard, engine: LiveEngine, inbox: Inbox, latency_compensation: bool,
                 duration_s: float | None, status: Callable[[float, LiveEngine, LiveReport], None] | None,
                 now: Callable[[], float], report: LiveReport) -> None:
    """From the ramp to rest to the end of the loop (safe_show ramps back to rest after it)."""
    rig, perf = guard.bus.rig, report.performance
    latency = rig.latency_ms / 1000.0 if latency_compensation else 0.0
    perf.compensation = engine.compensate(compensation_for(rig, latency_compensation))
    guard.ramp_to(rig.rest_ticks(), DeadlineClock(now(), now))  # stopped early: the loop ends at once
    start = now()
    engine.start(engine.rest, 0.0)
    inbox.begin(start)
    if engine.planner.beats.link is not None:  # the Link session's beats in this session's seconds
        engine.planner.beats.link.origin_monotonic_s = start
    clock = DeadlineClock(start, now)
    source = LiveFrames(engine, inbox, clock, latency, duration_s, report)
    progress = None if status is None else (lambda t, _perf: status(t, engine, report))
    run_frames(guard, source, clock, progress)
    report.ended = perf.ended
    perf.duration_s = clock.elapsed()
    record_timing(perf, clock)
    perf.performance_start = start


class LiveFrames:
    """The frame source (robot/safety/loop.py) of a live session: frame k at session time k periods,
    for the servos `latency_s` later; between frames the inbox is fed to the engine (and it replans when
    there is time: `_wait_feeding`). Ends when the input vanishes, `duration_s` passes, or a script has
    ended and the robot is idle. Woken a period or more late, it writes the frame due now (the engine
    steps through the ones passed over, unwritten, so its limits hold)."""

    def __init__(self, engine: LiveEngine, inbox: Inbox, clock: DeadlineClock, latency_s: float,
                 duration_s: float | None, report: LiveReport) -> None:
        self.engine, self.inbox, self.clock, self.report = engine, inbox, clock, report
        self.latency_s, self.duration_s = latency_s, duration_s
        self.budget = deque([REPLAN_BUDGET_S], maxlen=50)  # recent replan durations (s)
        self.react = engine.options.delay_s == 0  # (delay mode plans ahead: its notes are in the plan in time)
        self.next_grid = 0  # the next frame's index on the control grid (session time / period)
        self.reflected_unwritten: list[float] = []  # notes first reflected in a dropped frame (arrival s)

    def next_frame(self) -> Frame | str:
        engine, inbox, clock = self.engine, self.inbox, self.clock
        grid = self.next_grid
        t = grid * engine.dt
        if not inbox.alive():
            engine.all_notes_off(t)
            return INPUT_GONE
        if self.duration_s is not None and t >= self.duration_s:
            return TIME_UP
        if inbox.finished() and engine.idle and t > 1.0:
            return END_OF_INPUT
        if not self._wait_feeding(clock.start + t, t + self.latency_s):
            behind = frames_behind(clock.wait_until(t), engine.dt)
            _feed(engine, inbox, clock.start)
            if behind:  # woken late: the frame due now; the engine still steps through the ones passed over
                for passed in range(behind):
                    engine.frame(t + passed * engine.dt + self.latency_s)
                    self.reflected_unwritten.extend(engine.reflected)
                self.report.performance.dropped_frames += behind
                grid += behind
                t = grid * engine.dt
        self.next_grid = grid + 1
        return Frame(engine.frame(t + self.latency_s), grid, 0.0, t)

    def written(self, frame: Frame) -> None:
        arrivals = self.reflected_unwritten + self.engine.reflected
        if arrivals:  # the frame just written is the first to reflect these notes
            written = self.clock.now() - self.clock.start
            self.report.reflect_ms.extend((written - a) * 1000.0 for a in arrivals)
            self.report.reflected_at.extend((a, written) for a in arrivals)
            self.reflected_unwritten = []

    def _wait_feeding(self, deadline: float, frame_t: float) -> bool:
        """Until the frame's deadline (monotonic s): take what arrives and, when there is time before the
        deadline, replan at once for that frame (session time `frame_t`) — a note that came just before
        is reflected in it, and a periodic replan is done early instead of delaying the frame's write. In
        react mode a new melody note is planned at once, however close the deadline, and the frame goes
        out as soon as it is planned: True (a note waits for its replan, not for the next deadline too) —
        but never more than one period before its deadline, so frames written early cannot run ahead of
        the clock (a flood of notes would otherwise write them back to back: the motion faster than its
        limits)."""
        engine, inbox, now, start = self.engine, self.inbox, self.clock.now, self.clock.start
        while True:
            remaining = deadline - now()
            if remaining > SPIN_S or self.react:
                _feed(engine, inbox, start)
            if self.react and engine.waiting_arrivals:
                self._timed_replan(frame_t)
                remaining = deadline - now()
            if self.react and engine.notes_to_reflect and remaining <= engine.dt:
                return True
            if remaining <= SPIN_S:
                return False
            if engine.replan_due(frame_t) and remaining > statistics.median(self.budget) * BUDGET_MARGIN:
                self._timed_replan(frame_t)
                continue
            time.sleep(min(POLL_S, remaining - SPIN_S))

    def _timed_replan(self, frame_t: float) -> None:
        began = self.clock.now()
        self.engine.prepare(frame_t)
        self.budget.append(self.clock.now() - began)


def _summarise(report: LiveReport, engine: LiveEngine) -> None:
    """The engine's counts into the report."""
    stats = engine.stats
    beat_map = engine.planner.beats.beat_map()
    if beat_map is not None:
        report.bpm, report.beat_source = beat_map.bpm, beat_map.source
    report.notes, report.melody_notes, report.replans = stats.notes, stats.melody_notes, stats.replans
    report.clocks = stats.clocks
    report.replan_ms = [s * 1000.0 for s in stats.replan_cpu_s]
    report.performance.ended = report.ended
