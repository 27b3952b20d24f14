"""The live loop: MIDI input → LiveEngine → one sync write per control period, with perform's safety.

Inputs are `Inbox`es: `PortInbox` (an rtmidi port, polled every millisecond, arrival times rebuilt
from RtMidi's own intervals) or `ScriptedInbox` (a schedule of messages released at their times:
rehearsal from a file, and the tests). `DelayedThru` forwards what arrives to a synth, `delay_s`
later (the --delay mode's music).
Safety is perform's (robot.perform.performer): verify and configure, refuse a servo outside its limits,
ramp from the present pose to rest, Bus Watchdog armed, telemetry and health checks, Ctrl-C → back to
rest and torque off, any failure → torque off at once. The input port vanishing ends every note and
stops the same safe way; a flood is taken at most `MAX_MESSAGES_PER_FRAME` messages per period.
"""

from __future__ import annotations

import heapq
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import mido
import numpy as np

from ..bus.driver import DynamixelBus
from ..perform.clock import DeadlineClock
from ..perform.performer import (
    PerformanceReport,
    PerformanceStopped,
    PerformOptions,
    StopRequest,
    ramp_frames,
    read_telemetry,
    record_timing,
    rest_ticks,
    run_ramp,
    start_safely,
    stop_at_rest,
    stopping_safely,
)
from .engine import LiveEngine

MAX_MESSAGES_PER_FRAME = 256
INBOX_SIZE = 8192  # beyond this the oldest waiting messages are dropped (a flood)
POLL_S = 0.001  # between frames the loop looks at the input this often
SPIN_S = 0.002  # ... until this close to the deadline (then DeadlineClock takes over)
REPLAN_BUDGET_S = 0.010  # a replan between frames starts only if a typical one (the median of the recent
BUDGET_MARGIN = 1.5  # ones, with this margin) fits before the deadline
RTMIDI_QUEUE = 4096  # messages RtMidi holds between two polls
OFFSET_CREEP_S = 0.0005  # the arrival-time anchor may move later by this per poll (clock drift)
PORT_CHECK_S = 2.0  # while the input is silent, check this often that its port still exists ...
PORT_SILENT_S = 1.0  # ... once it has been silent this long


class DelayedThru:
    """Forward messages to an output port `delay_s` after they arrived, on a thread of its own."""

    def __init__(self, port, delay_s: float, now: Callable[[], float] = time.monotonic) -> None:
        self.port, self.delay_s, self.now = port, delay_s, now
        self._queue: list[tuple[float, int, mido.Message]] = []
        self._count = 0
        self._wake = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="midi-thru", daemon=True)
        self._thread.start()

    def send(self, message: mido.Message, arrival: float) -> None:
        if self.delay_s <= 0:
            self.port.send(message)
            return
        with self._wake:
            self._count += 1
            heapq.heappush(self._queue, (arrival + self.delay_s, self._count, message))
            self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._stop and (not self._queue or self._queue[0][0] > self.now()):
                    self._wake.wait(None if not self._queue else max(0.0, self._queue[0][0] - self.now()))
                if self._stop:
                    return
                _, _, message = heapq.heappop(self._queue)
            self.port.send(message)

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=1.0)
        self.port.reset()  # all notes off on the synth


class Inbox:
    """Messages waiting for the control loop, each with its arrival time (monotonic seconds)."""

    def __init__(self, thru: DelayedThru | None = None) -> None:
        self.messages: deque[tuple[mido.Message, float]] = deque(maxlen=INBOX_SIZE)
        self.thru = thru

    def put(self, message: mido.Message, arrival: float) -> None:
        self.messages.append((message, arrival))
        if self.thru is not None and not message.is_realtime:
            self.thru.send(message, arrival)

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        out = []
        while self.messages and len(out) < limit:
            out.append(self.messages.popleft())
        return out

    def begin(self, start: float) -> None:
        """The session starts at monotonic time `start` (a script counts its times from there)."""

    def alive(self) -> bool:
        return True

    def finished(self) -> bool:
        """No more input will come (a script that has run out)."""
        return False

    def close(self) -> None:
        if self.thru is not None:
            self.thru.close()


class PortInbox(Inbox):
    """An rtmidi input port, read without a callback.

    A Python callback would run on RtMidi's thread — for JACK, inside JACK's process cycle — and wait
    there for the interpreter lock while the control loop plans, and JACK drops the cycle's events. So
    RtMidi queues the messages itself (with the time between them) and the loop takes them every
    millisecond; arrival times are rebuilt from those intervals, anchored to the monotonic clock by the
    smallest delay seen between a message and the poll that took it. The port's presence is checked
    while the input is silent (a port that sends is alive).
    """

    def __init__(self, name: str, thru: DelayedThru | None = None, now: Callable[[], float] = time.monotonic):
        import rtmidi

        super().__init__(thru)
        self.name, self.now = name, now
        api = getattr(rtmidi, f"API_{mido.backend.api}") if mido.backend.api else rtmidi.API_UNSPECIFIED
        self._rt = rtmidi.MidiIn(api, "midi-dancer", queue_size_limit=RTMIDI_QUEUE)
        self._rt.ignore_types(sysex=True, timing=False, active_sense=True)  # keep MIDI clock
        self._rt.open_port(self._rt.get_ports().index(name))
        self._rt_clock = 0.0  # seconds since the first message, from RtMidi's intervals
        self._offset: float | None = None  # monotonic − RtMidi clock
        self._last_message = self._last_check = now()
        self._alive = True

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        polled = self.now()
        raw = []
        while len(raw) < INBOX_SIZE and (item := self._rt.get_message()) is not None:
            data, delta = item
            self._rt_clock += delta
            raw.append((data, self._rt_clock))
        if raw:
            lag = polled - raw[-1][1]
            self._offset = lag if self._offset is None else min(lag, self._offset + OFFSET_CREEP_S)
            self._last_message = polled
            for data, t in raw:
                try:
                    self.put(mido.Message.from_bytes(data), t + self._offset)
                except ValueError:  # not a MIDI message mido knows: ignore it
                    continue
        return super().take(limit)

    def alive(self) -> bool:
        """Whether the port still exists; looked up (on this port's own client: a new client would make
        JACK reorder its graph and drop events) every PORT_CHECK_S while the input is silent."""
        now = self.now()
        if self._alive and now - self._last_message >= PORT_SILENT_S and now - self._last_check >= PORT_CHECK_S:
            self._last_check = now
            try:
                self._alive = self.name in self._rt.get_ports()
            except Exception:  # noqa: BLE001 - the MIDI system itself went away
                self._alive = False
        return self._alive

    def close(self) -> None:
        self._rt.close_port()
        self._rt.delete()
        super().close()


class ScriptedInbox(Inbox):
    """Messages released at given times (seconds after `begin`): a file played in, or a test's script."""

    def __init__(self, schedule: list[tuple[float, mido.Message]], thru: DelayedThru | None = None,
                 now: Callable[[], float] = time.monotonic, vanish_at_s: float | None = None) -> None:
        super().__init__(thru)
        self.schedule, self.now, self.vanish_at_s = sorted(schedule, key=lambda x: x[0]), now, vanish_at_s
        self._next, self._start = 0, None

    def begin(self, start: float) -> None:
        self._start = start

    def take(self, limit: int = MAX_MESSAGES_PER_FRAME) -> list[tuple[mido.Message, float]]:
        if self._start is not None:
            now = self.now() - self._start
            while self._next < len(self.schedule) and self.schedule[self._next][0] <= now:
                t, message = self.schedule[self._next]
                self._next += 1
                if self.vanish_at_s is None or t < self.vanish_at_s:
                    self.put(message, self._start + t)
        return super().take(limit)

    def alive(self) -> bool:
        return self.vanish_at_s is None or self._start is None or self.now() - self._start < self.vanish_at_s

    def finished(self) -> bool:
        return self._next >= len(self.schedule) and not self.messages


def _feed(engine: LiveEngine, inbox: Inbox, start: float) -> None:
    """What the inbox holds, into the engine, with arrival times in session seconds (since `start`)."""
    for message, arrival in inbox.take():
        engine.feed(message, arrival - start)


def _wait_feeding(engine: LiveEngine, inbox: Inbox, deadline: float, frame_t: float, start: float,
                  budget: deque, now: Callable[[], float]) -> None:
    """Until the frame's deadline (monotonic s): take what arrives and, when there is time before the
    deadline, replan at once for that frame — a note that came just before is reflected in it, and a
    periodic replan is done early instead of delaying the frame's write."""
    while True:
        remaining = deadline - now()
        if remaining <= SPIN_S:
            return
        _feed(engine, inbox, start)
        if engine.replan_due(frame_t) and remaining > statistics.median(budget) * BUDGET_MARGIN:
            began = now()
            engine.prepare(frame_t)
            budget.append(now() - began)
            continue
        time.sleep(min(POLL_S, remaining - SPIN_S))


@dataclass
class LiveReport:
    performance: PerformanceReport
    ended: str = "stopped (Ctrl-C / SIGTERM)"
    notes: int = 0
    melody_notes: int = 0
    clocks: int = 0
    replans: int = 0
    reflect_ms: list[float] = field(default_factory=list)  # note-on arrival → its first Goal Position write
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
    options: PerformOptions | None = None,
    stop: threading.Event | None = None,
    duration_s: float | None = None,
    status: Callable[[float, LiveEngine, LiveReport], None] | None = None,
    now: Callable[[], float] = time.monotonic,
) -> LiveReport:
    """Dance to the inbox until stopped (Ctrl-C), the input vanishes, `duration_s` passes or a script ends
    and the robot is back at rest; raises PerformanceStopped on a safety stop."""
    stop, options = stop or StopRequest(), options or PerformOptions()
    report = LiveReport(PerformanceReport("live"))
    present = start_safely(bus)
    bus.arm_watchdog(options.watchdog_20ms)
    try:
        _run_session(bus, engine, inbox, options, stop, duration_s, status, now, report, present)
    except PerformanceStopped as exc:
        report.ended = report.performance.ended
        _summarise(report, engine, bus)
        exc.report = report
        raise
    _summarise(report, engine, bus)
    return report


def _run_session(bus: DynamixelBus, engine: LiveEngine, inbox: Inbox, options: PerformOptions,
                 stop: threading.Event, duration_s: float | None,
                 status: Callable[[float, LiveEngine, LiveReport], None] | None, now: Callable[[], float],
                 report: LiveReport, present: np.ndarray) -> None:
    """From the ramp to rest to the ramp back: the live loop, under perform's safety."""
    rig = bus.rig
    dt = 1.0 / rig.control_hz
    latency = rig.latency_ms / 1000.0 if options.latency_compensation else 0.0
    with stopping_safely(bus, report=report.performance, watchdog_20ms=options.watchdog_20ms):
        rest = rest_ticks(rig)
        ramp = ramp_frames(rig, present, rest)
        reached = run_ramp(bus, ramp, dt, DeadlineClock(now(), now), stop)  # stopped early: the loop ends at once
        start = now()
        engine.start(engine.rest, 0.0)
        inbox.begin(start)
        clock = DeadlineClock(start, now)
        telemetry_every = max(1, round(rig.control_hz / options.telemetry_hz))
        health_every = max(1, round(rig.control_hz / options.health_hz))
        failures, goal, k = 0, ramp[max(reached - 1, 0)], 0
        budget = deque([REPLAN_BUDGET_S], maxlen=50)  # recent replan durations (s)
        perf = report.performance
        while True:
            t = k * dt
            if stop.is_set():
                report.ended = "stopped (Ctrl-C / SIGTERM)"
                break
            if not inbox.alive():
                engine.all_notes_off(t)
                report.ended = "the MIDI input disappeared"
                break
            if duration_s is not None and t >= duration_s:
                report.ended = "time is up (--duration)"
                break
            if inbox.finished() and engine.idle and t > 1.0:
                report.ended = "end of input"
                break
            _wait_feeding(engine, inbox, start + t, t + latency, start, budget, now)
            clock.wait_until(t)
            _feed(engine, inbox, start)
            goal = engine.frame(t + latency)
            bus.write_goals(goal)
            if engine.reflected:  # the frame just written is the first to reflect these notes
                written = now() - start
                report.reflect_ms.extend((written - a) * 1000.0 for a in engine.reflected)
            perf.commands += 1
            perf.frames = k + 1
            if k % telemetry_every == 0:
                failures = read_telemetry(bus, perf, clock, 0.0, failures, options,
                                          check_health=k % health_every == 0)
            if status is not None:
                status(t, engine, report)
            k += 1
        perf.duration_s = clock.elapsed()
        record_timing(perf, clock)
        perf.performance_start = start
        stop_at_rest(bus, np.asarray(goal), options.hold, stop, now)


def _summarise(report: LiveReport, engine: LiveEngine, bus: DynamixelBus) -> None:
    """The engine's counts into the report."""
    stats = engine.stats
    beat_map = engine.planner.beats.beat_map()
    if beat_map is not None:
        report.bpm, report.beat_source = beat_map.bpm, beat_map.source
    report.notes, report.melody_notes, report.replans = stats.notes, stats.melody_notes, stats.replans
    report.clocks = stats.clocks
    report.replan_ms = [s * 1000.0 for s in stats.replan_cpu_s]
    report.performance.ended = report.ended
    report.performance.bytes_written = bus.bytes_written
