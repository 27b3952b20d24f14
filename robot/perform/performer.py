"""The performance loop: safe start, streaming on deadlines, telemetry, music, safe stop, report.

Safety (docs/performing.md): the rig is verified and configured first; a servo outside its calibrated
limits refuses the start; Goal Position is set to the present position before torque on; the start
ramps from the present pose to the first frame within speed limits; every value written is checked
against the limits (DynamixelBus.write_goals); the Bus Watchdog is armed while performing; the end,
Ctrl-C or SIGTERM (a `stop` event) ramps to the rest pose and turns torque off (unless `hold`); a
second Ctrl-C during a ramp to rest turns torque off where the robot is. A hardware error, a servo that
stops answering or a lost link turns torque off at once and raises `PerformanceStopped` (exit code 3).
A Bus Watchdog trip (the controller fell silent: the servos stopped where they were, torque on) is
recovered: the watchdog is cleared and the robot ramps from where it stopped to rest before the stop is
reported. The servos' state (hardware errors, watchdog) is read during every ramp and before and after
the ramp to rest, and the end is verified: every joint at rest, torque read back off. A performance that
does not end that way is a safety stop, never a success. The report of a stopped performance travels
with the exception (`PerformanceStopped.report`).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from midi_dancer.planner.errors import MidiDancerError

from ..bus.driver import BusError, DynamixelBus
from ..bus.errors import LinkLost
from ..dynamixel.control_table import (
    BUS_WATCHDOG,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    WATCHDOG_MAX,
    WATCHDOG_TRIPPED,
    WATCHDOG_UNIT_S,
    describe_hardware_error,
)
from ..rig import TICKS_PER_REV, Rig, ramp_duration_s
from ..trajectory import JointTrajectory
from .clock import DeadlineClock
from .music import MidiPlayer
from .profiled import MAX_PIECE_S, profile_commands

MIN_RAMP_S = 1.0


REST_TOLERANCE_DEG = 5.0  # the end is "at rest" when every joint is this close to its rest angle
SETTLE_S = 0.5  # ... within this long after the last ramp frame
STATE_CHECK_HZ = 5.0  # servo state (errors, watchdog) reads per second during ramps
STATE_READ_ATTEMPTS = 3  # a state read that fails is made again this often before it is a stop (a busy machine)


class PerformanceStopped(MidiDancerError):
    """The performance was stopped for safety (hardware error, silent servo, watchdog, lost link, not at
    rest at the end): exit code 3. `report` is the report of the part performed, when there is one."""

    exit_code = 3
    report: object | None = None


class WatchdogTripped(PerformanceStopped):
    """The Bus Watchdog stopped the servos (the controller was silent too long): they hold where they
    stopped, with torque on, and ignore goals until it is cleared."""


class StopRequest(threading.Event):
    """Set by Ctrl-C / SIGTERM; `count` says how many came (a second one during a ramp to rest means
    "torque off now")."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def request(self) -> None:
        self.count += 1
        self.set()


def stop_count(stop: threading.Event | None) -> int:
    """How many stops were asked for (0 or 1 for a plain Event)."""
    return getattr(stop, "count", int(stop is not None and stop.is_set()))


@dataclass(frozen=True)
class PerformOptions:
    streaming: str = "dense"  # or "profiled"
    latency_compensation: bool = True
    hold: bool = False
    audio_offset_s: float = 0.0
    telemetry_hz: float = 10.0
    health_hz: float = 6.0  # errors, watchdog and temperature each get a third of these reads
    max_failures: int = 3
    watchdog_20ms: int = 10  # 200 ms (dense); profiled streaming arms it for its longest gap


@dataclass
class PerformanceReport:
    streaming: str
    frames: int = 0
    commands: int = 0
    overruns: int = 0
    jitter_p50_ms: float = 0.0
    jitter_p99_ms: float = 0.0
    comm_errors: int = 0
    health_checks: int = 0
    max_temperature_c: dict[int, int] = field(default_factory=dict)
    bytes_written: int = 0
    duration_s: float = 0.0
    start_ramp_s: float = 0.0
    ended: str = "end of song"
    telemetry_t_s: list[float] = field(default_factory=list)
    telemetry_ticks: list[list[int]] = field(default_factory=list)
    performance_start: float = 0.0  # monotonic time of trajectory time 0

    def as_dict(self) -> dict:
        """Every figure, and the last good state: the last positions read (ticks, rig joint order) and
        when (s of the performance) — after a safety stop, where the robot was."""
        out = {k: v for k, v in self.__dict__.items() if not k.startswith("telemetry")}
        out["last_telemetry"] = ({"t_s": round(self.telemetry_t_s[-1], 3), "ticks": self.telemetry_ticks[-1]}
                                 if self.telemetry_t_s else None)
        return out


def ramp_frames(rig: Rig, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Frames (m, J) in ticks from start to end at the rig's control rate, with a smoothstep, slow enough
    for every joint."""
    degrees = np.abs(np.asarray(end) - np.asarray(start)) * 360.0 / TICKS_PER_REV
    duration = max(MIN_RAMP_S, max(ramp_duration_s(j.max_velocity_dps, d) for j, d in zip(rig.joints, degrees,
                                                                                         strict=True)))
    u = np.linspace(0.0, 1.0, max(2, int(round(duration * rig.control_hz)) + 1))[:, None]
    return np.rint(start + (end - start) * (3 * u * u - 2 * u**3)).astype(np.int64)


def record_timing(report: PerformanceReport, clock: DeadlineClock) -> None:
    """How late the loop's deadlines were (p50, p99 ms) and its overruns, into the report."""
    late = np.array(clock.lateness) * 1000.0
    if len(late):
        report.jitter_p50_ms, report.jitter_p99_ms = float(np.percentile(late, 50)), float(np.percentile(late, 99))
    report.overruns = clock.overruns


def perform(
    bus: DynamixelBus,
    trajectory: JointTrajectory,
    key_times_s: np.ndarray,
    options: PerformOptions = PerformOptions(),
    stop: threading.Event | None = None,
    music: MidiPlayer | None = None,
    progress: Callable[[float, PerformanceReport], None] | None = None,
    now: Callable[[], float] = time.monotonic,
) -> PerformanceReport:
    """Perform a trajectory on an open bus; returns the report (raises PerformanceStopped, with the
    report of the part performed, on a safety stop)."""
    rig = bus.rig
    stop = stop or StopRequest()
    report = PerformanceReport(options.streaming)
    joints = [next(j for j in rig.joints if j.name == name) for name in trajectory.names]
    if [j.name for j in joints] != [j.name for j in rig.joints]:
        raise BusError("the trajectory's joints do not match the rig's (retarget for this rig)")
    frames = trajectory.to_ticks(rig)
    dt = 1.0 / rig.control_hz
    latency = rig.latency_ms / 1000.0 if options.latency_compensation else 0.0

    schedule = command_schedule(trajectory, frames, key_times_s, options.streaming == "profiled")
    present = start_safely(bus, profiled=options.streaming == "profiled")
    watchdog = options.watchdog_20ms
    if options.streaming == "profiled":  # commands come at most MAX_PIECE_S apart
        watchdog = min(WATCHDOG_MAX, int(np.ceil(MAX_PIECE_S / WATCHDOG_UNIT_S)) + 10)
    bus.arm_watchdog(watchdog)
    clock = DeadlineClock(now() + 0.05, now)
    try:
        with stopping_safely(bus, music, report, watchdog):
            ramp_in = ramp_frames(rig, present, frames[0])
            report.start_ramp_s = len(ramp_in) * dt
            reached = run_ramp(bus, ramp_in, dt, clock, stop)
            last = ramp_in[max(reached - 1, 0)]
            offset = report.start_ramp_s
            report.performance_start = clock.start + offset
            if reached == len(ramp_in):
                last = _stream(bus, trajectory, frames, schedule, options, stop, music, progress, clock, report,
                               offset - latency)
            else:
                report.ended = "stopped (Ctrl-C / SIGTERM) during the start ramp"
            position = bus.present_ticks() if options.streaming == "profiled" else np.asarray(last)
            if options.streaming == "profiled":
                bus.configure(profiled=False)
                bus.write_goals(position)
                bus.torque(True)
            stop_at_rest(bus, np.asarray(position), options.hold, stop, now)
            if music is not None:  # after the ramp: the song's last messages are out by then
                music.stop()
    finally:
        record_timing(report, clock)
    report.bytes_written = bus.bytes_written
    return report


def command_schedule(trajectory: JointTrajectory, frames: np.ndarray, key_times_s: np.ndarray,
                     profiled: bool) -> Iterable[tuple[float, Any]]:
    """(trajectory time s, what to write) in order: every frame (lazily: nothing per frame is built
    ahead), or the profiled commands (planned here, before the watchdog is armed)."""
    if profiled:
        return [(c.t_s, c) for c in profile_commands(trajectory.times_s, frames, key_times_s)]
    return ((float(trajectory.times_s[k]), frames[k]) for k in range(len(frames)))


def _stream(bus: DynamixelBus, trajectory: JointTrajectory, frames: np.ndarray, schedule: Iterable[tuple[float, Any]],
            options: PerformOptions, stop: threading.Event, music: MidiPlayer | None,
            progress: Callable[[float, PerformanceReport], None] | None, clock: DeadlineClock,
            report: PerformanceReport, lead_s: float) -> np.ndarray:
    """The show itself: every frame (or profiled command) at its deadline (trajectory time + `lead_s`
    on `clock`), telemetry and health reads between; returns the last goal written (ticks)."""
    rig = bus.rig
    dt = 1.0 / rig.control_hz
    offset = report.start_ramp_s
    if music is not None:
        music.clock = DeadlineClock(clock.start, clock.now)
        music.offset_s = offset + options.audio_offset_s
        music.start()
    clock.lateness.clear()
    last = frames[0]
    telemetry_every = max(1, round(rig.control_hz / options.telemetry_hz))
    health_every = max(1, round(rig.control_hz / options.health_hz))
    failures = 0
    profiled = options.streaming == "profiled"
    for n, (t, item) in enumerate(schedule):
        if stop.is_set():
            report.ended = "stopped (Ctrl-C / SIGTERM)"
            return last
        clock.wait_until(t + lead_s)
        if profiled:
            bus.write_goals(item.goal_ticks, profile=(item.accel_ms, item.move_ms))
            last = item.goal_ticks
        else:
            bus.write_goals(item)
            last = item
        report.commands += 1
        report.frames = n + 1
        report.duration_s = t
        frame_index = int(round(t / dt))
        if frame_index % telemetry_every == 0 or profiled:
            failures = read_telemetry(bus, report, clock, offset, failures, options,
                                      check_health=frame_index % health_every == 0 or profiled)
        if progress is not None:
            progress(t, report)
    if profiled and not stop.is_set():
        clock.wait_until(offset + float(trajectory.times_s[-1]))
    report.duration_s = clock.elapsed() - offset
    return last


def start_safely(bus: DynamixelBus, profiled: bool = False) -> np.ndarray:
    """Verify and configure the rig, refuse a servo outside its limits, hold the present pose and turn
    torque on; returns the present position (ticks per rig joint)."""
    bus.verify()
    bus.configure(profiled=profiled)
    present = bus.present_ticks()
    for joint, tick in zip(bus.rig.joints, present, strict=True):
        low, high = joint.tick_limits()
        if not low <= tick <= high:
            raise BusError(f"servo {joint.servo_id} ({joint.name}) is at {joint.from_ticks(tick) * 57.2958:.1f}°, "
                           f"outside its limits {joint.min_deg:g}…{joint.max_deg:g}°: move it inside by hand and retry")
    bus.write_goals(present)
    bus.torque(True)
    return present


def run_ramp(bus: DynamixelBus, frames: np.ndarray, dt: float, clock: DeadlineClock,
             stop: threading.Event | None = None, since: int | None = None) -> int:
    """Write ramp frames one period apart from the clock's start, reading the servos' state (errors,
    watchdog) STATE_CHECK_HZ times a second; stops early when more than `since` stops (default: the
    count now) have been asked for. Returns how many frames were written."""
    since = stop_count(stop) if since is None else since
    check_every = max(1, round(1.0 / (STATE_CHECK_HZ * dt)))
    for k, goal in enumerate(frames):
        if stop_count(stop) > since:
            return k
        clock.wait_until(k * dt)
        bus.write_goals(goal)
        if k % check_every == check_every - 1:
            check_servo_state(bus)
    return len(frames)


def rest_ticks(rig: Rig) -> np.ndarray:
    """The rest pose of every rig joint, in ticks."""
    return np.array([int(j.to_ticks(np.radians([j.rest_deg]))[0]) for j in rig.joints])


def stop_at_rest(bus: DynamixelBus, position: np.ndarray, hold: bool, stop: threading.Event | None = None,
                 now: Callable[[], float] = time.monotonic) -> None:
    """The safe stop: check the servos can move, ramp from `position` (ticks) to the rest pose, check
    again, verify every joint arrived, then torque off (read back) or hold. A further stop request
    during the ramp turns torque off where the robot is. Raises PerformanceStopped when the robot did
    not end at rest."""
    rig = bus.rig
    since = stop_count(stop)
    check_servo_state(bus)  # a stopped servo would ignore the ramp
    frames = ramp_frames(rig, position, rest_ticks(rig))
    if run_ramp(bus, frames, 1.0 / rig.control_hz, DeadlineClock(now(), now), stop, since) < len(frames):
        bus.torque_off_confirmed()
        raise PerformanceStopped("stopped again during the ramp to rest: torque turned off where the robot was")
    check_servo_state(bus)
    verify_at_rest(bus, now)
    if hold:
        bus.arm_watchdog(0)
    else:
        bus.torque_off_confirmed()


def verify_at_rest(bus: DynamixelBus, now: Callable[[], float] = time.monotonic) -> None:
    """Every joint within REST_TOLERANCE_DEG of its rest angle within SETTLE_S, or PerformanceStopped."""
    rest = rest_ticks(bus.rig)
    tolerance = np.array([REST_TOLERANCE_DEG * TICKS_PER_REV / 360.0] * len(rest))
    deadline = now() + SETTLE_S
    off, failure = None, None
    while True:
        try:
            off = np.abs(bus.present_ticks() - rest)
        except LinkLost:
            raise
        except BusError as exc:  # a lost reply: read again until the deadline
            failure = exc
        if (off is not None and np.all(off <= tolerance)) or now() >= deadline:
            break
        time.sleep(0.02)
    if off is None:
        raise failure or BusError("no position could be read")
    if np.any(off > tolerance):
        worst = int(np.argmax(off))
        joint = bus.rig.joints[worst]
        degrees = off[worst] * 360.0 / TICKS_PER_REV
        raise PerformanceStopped(f"servo {joint.servo_id} ({joint.name}) ended {degrees:.1f}° from its rest pose: "
                                 "the robot did not reach rest")


def check_servo_state(bus: DynamixelBus, attempts: int = STATE_READ_ATTEMPTS) -> None:
    """Read every servo's Hardware Error Status and Bus Watchdog; raise PerformanceStopped for an error
    and WatchdogTripped for a tripped watchdog. A read that fails after the driver's own tries is made
    again, up to `attempts` times (each read is an instruction, so the servos' watchdog stays fed): a
    reply lost or late on a busy machine is not a stop, a servo silent through all of them is (BusError)."""
    for attempt in range(attempts):
        try:
            errors, watchdog = bus.hardware_errors(), bus.read_items(BUS_WATCHDOG, 1)
            break
        except LinkLost:
            raise
        except BusError:
            if attempt == attempts - 1:
                raise
    _raise_for_errors(bus, errors)
    _raise_for_watchdog(bus, watchdog)


def _raise_for_errors(bus: DynamixelBus, errors: dict[int, int]) -> None:
    if errors:
        sid, bits = next(iter(errors.items()))
        raise PerformanceStopped(f"servo {sid} ({_name(bus, sid)}): hardware error: {describe_hardware_error(bits)}")


def _raise_for_watchdog(bus: DynamixelBus, watchdog: dict[int, int]) -> None:
    tripped = [sid for sid, v in watchdog.items() if v == WATCHDOG_TRIPPED]
    if tripped:
        raise WatchdogTripped(f"servo {tripped[0]} ({_name(bus, tripped[0])}): bus watchdog tripped "
                              "(the controller fell silent for too long)")


@contextlib.contextmanager
def stopping_safely(bus: DynamixelBus, music: MidiPlayer | None = None, report: PerformanceReport | None = None,
                    watchdog_20ms: int = 10):
    """On any exception inside: a watchdog trip is recovered (cleared, ramp to rest from where the servos
    stopped, torque off); anything else turns torque off at once (and music off). Then it is raised — a
    bus failure as PerformanceStopped (exit code 3) — with `report` (its `ended` says why) attached."""
    try:
        yield
    except WatchdogTripped as exc:
        _recover_to_rest(bus, music, watchdog_20ms)
        raise _with_report(exc, report, bus) from None
    except (PerformanceStopped, BusError) as exc:
        _emergency_stop(bus, music)
        stopped = exc if isinstance(exc, PerformanceStopped) else PerformanceStopped(str(exc))
        raise _with_report(stopped, report, bus) from None
    except BaseException:
        _emergency_stop(bus, music)
        raise


def _with_report(exc: PerformanceStopped, report: PerformanceReport | None, bus: DynamixelBus) -> PerformanceStopped:
    if report is not None:
        report.ended = f"safety stop: {exc}"
        report.bytes_written = bus.bytes_written
        exc.report = report
    return exc


def _recover_to_rest(bus: DynamixelBus, music: MidiPlayer | None, watchdog_20ms: int) -> None:
    """After a watchdog trip: clear it, hold where the servos stopped, ramp to rest, torque off. If that
    fails too, torque off at once. Never raises."""
    if music is not None:
        music.stop()
    try:
        bus.arm_watchdog(0)  # clears the trip: goals are accepted again
        present = bus.present_ticks()
        bus.write_goals(present)
        bus.arm_watchdog(watchdog_20ms)
        stop_at_rest(bus, present, hold=False)
    except Exception:  # noqa: BLE001 - the gentle way failed: the hard way
        _emergency_stop(bus, None)


def read_telemetry(bus: DynamixelBus, report: PerformanceReport, clock: DeadlineClock, offset: float, failures: int,
               options: PerformOptions, check_health: bool) -> int:
    """Read positions (and at the health rate errors, watchdog, temperature); returns consecutive failures."""
    try:
        positions = bus.read_items(PRESENT_POSITION, 4, signed=True)
        report.telemetry_t_s.append(clock.elapsed() - offset)
        report.telemetry_ticks.append([positions[j.servo_id] for j in bus.rig.joints])
        if check_health:  # one small read per health tick, in turn: errors, watchdog, temperature
            report.health_checks += 1
            item = report.health_checks % 3
            if item == 0:
                _raise_for_errors(bus, bus.hardware_errors())
            elif item == 1:
                _raise_for_watchdog(bus, bus.read_items(BUS_WATCHDOG, 1))
            else:
                for sid, temp in bus.read_items(PRESENT_TEMPERATURE, 1).items():
                    report.max_temperature_c[sid] = max(temp, report.max_temperature_c.get(sid, 0))
        return 0
    except BusError as exc:
        if isinstance(exc, LinkLost):  # the link is gone: no retry
            raise
        report.comm_errors += 1
        if failures + 1 >= options.max_failures:
            raise PerformanceStopped(f"{exc} — {failures + 1} telemetry reads in a row failed") from None
        return failures + 1


def _name(bus: DynamixelBus, servo_id: int) -> str:
    return next((j.name for j in bus.rig.joints if j.servo_id == servo_id), "?")


def _emergency_stop(bus: DynamixelBus, music: MidiPlayer | None) -> None:
    """Torque off everywhere, as fast as possible; never raises."""
    if music is not None:
        music.stop()
    for _ in range(3):
        try:
            bus.torque_off_confirmed()
            return
        except Exception:  # noqa: BLE001 - keep trying, then give up quietly: we are already failing
            with contextlib.suppress(Exception):
                bus.torque(False)  # at least send it, even if a servo cannot confirm
            time.sleep(0.01)
