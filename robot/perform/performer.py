"""The performance loop: safe start, streaming on deadlines, telemetry, music, safe stop, report.

Safety (docs/performing.md): the rig is verified and configured first; a servo outside its calibrated
limits refuses the start; Goal Position is set to the present position before torque on; the start
ramps from the present pose to the first frame within speed limits; every value written is checked
against the limits (DynamixelBus.write_goals); the Bus Watchdog is armed while performing; the end,
Ctrl-C or SIGTERM (a `stop` event) ramps to the rest pose and turns torque off (unless `hold`); a
hardware error, a servo that stops answering or a watchdog trip turns torque off at once and raises
`PerformanceStopped` (exit code 3).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.errors import MidiDancerError
from robot.dynamixel.driver import (
    BUS_WATCHDOG,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    WATCHDOG_TRIPPED,
    BusError,
    DynamixelBus,
    describe_hardware_error,
)
from robot.perform.clock import DeadlineClock
from robot.perform.music import MidiPlayer
from robot.perform.profiled import MAX_PIECE_S, profile_commands
from robot.rig import TICKS_PER_REV, Rig
from robot.trajectory import JointTrajectory

RAMP_SPEED_FRACTION = 0.3  # ramps move at most this share of each joint's speed limit
MIN_RAMP_S = 1.0


class PerformanceStopped(MidiDancerError):
    """The performance was stopped for safety (hardware error, silent servo, watchdog): exit code 3."""

    exit_code = 3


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
        return {k: v for k, v in self.__dict__.items() if not k.startswith("telemetry")}


def ramp_frames(rig: Rig, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Frames (m, J) in ticks from start to end at the rig's control rate, with a smoothstep, slow enough
    for every joint."""
    speed_ticks_s = np.array([j.max_velocity_dps for j in rig.joints]) * TICKS_PER_REV / 360.0
    duration = max(MIN_RAMP_S, float(np.max(np.abs(end - start) * 1.5 / (RAMP_SPEED_FRACTION * speed_ticks_s))))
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
    """Perform a trajectory on an open bus; returns the report (raises PerformanceStopped on a safety stop)."""
    rig = bus.rig
    stop = stop or threading.Event()
    report = PerformanceReport(options.streaming)
    joints = [next(j for j in rig.joints if j.name == name) for name in trajectory.names]
    if [j.name for j in joints] != [j.name for j in rig.joints]:
        raise BusError("the trajectory's joints do not match the rig's (retarget for this rig)")
    frames = trajectory.to_ticks(rig)
    dt = 1.0 / rig.control_hz
    latency = rig.latency_ms / 1000.0 if options.latency_compensation else 0.0

    present = start_safely(bus, profiled=options.streaming == "profiled")
    watchdog = options.watchdog_20ms
    if options.streaming == "profiled":  # commands come at most MAX_PIECE_S apart
        watchdog = min(127, int(np.ceil(MAX_PIECE_S / 0.020)) + 10)
    bus.arm_watchdog(watchdog)
    with stopping_safely(bus, music):
        ramp_in = ramp_frames(rig, present, frames[0])
        report.start_ramp_s = len(ramp_in) * dt
        clock = DeadlineClock(now() + 0.05, now)
        run_ramp(bus, ramp_in, dt, clock)
        offset = report.start_ramp_s
        report.performance_start = clock.start + offset
        if music is not None:
            music.clock = DeadlineClock(clock.start, now)
            music.offset_s = offset + options.audio_offset_s
            music.start()
        clock.lateness.clear()
        last = frames[0]
        telemetry_every = max(1, round(rig.control_hz / options.telemetry_hz))
        health_every = max(1, round(rig.control_hz / options.health_hz))
        failures = 0
        if options.streaming == "profiled":
            schedule = [(c.t_s, c) for c in profile_commands(trajectory.times_s, frames, key_times_s)]
        else:
            schedule = [(float(t), frames[k]) for k, t in enumerate(trajectory.times_s)]
        for n, (t, item) in enumerate(schedule):
            if stop.is_set():
                report.ended = "stopped (Ctrl-C / SIGTERM)"
                break
            clock.wait_until(offset + t - latency)
            if options.streaming == "profiled":
                bus.write_goals(item.goal_ticks, profile=(item.accel_ms, item.move_ms))
                last = item.goal_ticks
            else:
                bus.write_goals(item)
                last = item
            report.commands += 1
            report.frames = n + 1
            frame_index = int(round(t / dt))
            if frame_index % telemetry_every == 0 or options.streaming == "profiled":
                failures = read_telemetry(bus, report, clock, offset, failures, options,
                                      check_health=frame_index % health_every == 0 or options.streaming == "profiled")
            if progress is not None:
                progress(t, report)
        if options.streaming == "profiled" and not stop.is_set():
            clock.wait_until(offset + float(trajectory.times_s[-1]))
        report.duration_s = clock.elapsed() - offset
        record_timing(report, clock)
        position = bus.present_ticks() if options.streaming == "profiled" else np.asarray(last)
        if options.streaming == "profiled":
            bus.configure(profiled=False)
            bus.write_goals(position)
            bus.torque(True)
        stop_at_rest(bus, np.asarray(position), options.hold, now)
        if music is not None:  # after the ramp: the song's last messages are out by then
            music.stop()
    report.bytes_written = bus.bytes_written
    return report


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


def run_ramp(bus: DynamixelBus, frames: np.ndarray, dt: float, clock: DeadlineClock) -> None:
    """Write ramp frames one period apart from the clock's start."""
    for k, goal in enumerate(frames):
        clock.wait_until(k * dt)
        bus.write_goals(goal)


def rest_ticks(rig: Rig) -> np.ndarray:
    """The rest pose of every rig joint, in ticks."""
    return np.array([int(j.to_ticks(np.radians([j.rest_deg]))[0]) for j in rig.joints])


def stop_at_rest(bus: DynamixelBus, position: np.ndarray, hold: bool,
                 now: Callable[[], float] = time.monotonic) -> None:
    """The safe stop: ramp from `position` (ticks) to the rest pose, then torque off (or hold)."""
    rig = bus.rig
    run_ramp(bus, ramp_frames(rig, position, rest_ticks(rig)), 1.0 / rig.control_hz, DeadlineClock(now(), now))
    if hold:
        bus.arm_watchdog(0)
    else:
        bus.torque_off_confirmed()


@contextlib.contextmanager
def stopping_safely(bus: DynamixelBus, music: MidiPlayer | None = None):
    """On any exception inside: torque off at once (and music off), then raise it — a bus failure as
    PerformanceStopped (exit code 3)."""
    try:
        yield
    except PerformanceStopped:
        _emergency_stop(bus, music)
        raise
    except BusError as exc:
        _emergency_stop(bus, music)
        raise PerformanceStopped(str(exc)) from None
    except BaseException:
        _emergency_stop(bus, music)
        raise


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
                errors = bus.hardware_errors()
                if errors:
                    sid, bits = next(iter(errors.items()))
                    raise PerformanceStopped(f"servo {sid} ({_name(bus, sid)}): hardware error: "
                                             f"{describe_hardware_error(bits)}")
            elif item == 1:
                tripped = [sid for sid, v in bus.read_items(BUS_WATCHDOG, 1).items() if v == WATCHDOG_TRIPPED]
                if tripped:
                    raise PerformanceStopped(f"servo {tripped[0]} ({_name(bus, tripped[0])}): bus watchdog tripped "
                                             "(the controller fell silent for too long)")
            else:
                for sid, temp in bus.read_items(PRESENT_TEMPERATURE, 1).items():
                    report.max_temperature_c[sid] = max(temp, report.max_temperature_c.get(sid, 0))
        return 0
    except BusError as exc:
        if isinstance(exc, PerformanceStopped):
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
