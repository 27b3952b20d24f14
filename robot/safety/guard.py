"""A show under the safety rules (docs/performing.md, "Safety"), for `perform` and `live` alike.

The rig is verified and configured first; a servo outside its calibrated limits refuses the start;
Goal Position is set to the present position before torque on; the start ramps from the present pose
within speed limits; every value written is checked against the limits (DynamixelBus.write_goals); the
Bus Watchdog is armed while performing; the end, Ctrl-C or SIGTERM (a `stop` event) ramps to the rest
pose and turns torque off (unless `hold`); a second Ctrl-C during a ramp to rest turns torque off where
the robot is. A hardware error, a servo that stops answering or a lost link turns torque off at once
and raises `PerformanceStopped` (exit code 3). A Bus Watchdog trip (the controller fell silent: the
servos stopped where they were, torque on) is recovered: the watchdog is cleared and the robot ramps
from where it stopped to rest before the stop is reported. The servos' state (hardware errors,
watchdog) is read during every ramp and before and after the ramp to rest, and the end is verified:
every joint at rest, torque read back off. A show that does not end that way is a safety stop, never a
success. The report of a stopped show travels with the exception (`PerformanceStopped.report`).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..bus.driver import BusError, DynamixelBus
from ..bus.errors import LinkLost
from ..bus.reads import ServoState
from ..deadlines import REALTIME_SPIN_S, SPIN_S, DeadlineClock, collector_kept_short
from ..dynamixel.control_table import BUS_WATCHDOG, WATCHDOG_TRIPPED, WATCHDOG_UNIT_S, describe_hardware_error
from ..dynamixel.models import degrees_to_ticks, ticks_to_degrees
from ..realtime import Realtime, realtime_thread
from ..rig import WATCHDOG_S, Rig, ramp_duration_s
from .stops import (
    END_OF_SONG,
    SAFETY_STOP,
    PerformanceStopped,
    StopRequest,
    WatchdogTripped,
    stop_count,
    stop_reason,
)
from .supervision import FollowingWatch

MIN_RAMP_S = 1.0
REST_TOLERANCE_DEG = 5.0  # the end is "at rest" when every joint is this close to its rest angle
SETTLE_S = 0.5  # ... within this long after the last ramp frame
STATE_CHECK_HZ = 5.0  # servo state (errors, watchdog) reads per second during ramps
CLOCK_LEAD_S = 0.05  # a ramp's first frame is this long after its clock starts: it is never late
STATE_READ_ATTEMPTS = 3  # a state read that fails is made again this often before it is a stop (a busy machine)


class Music(Protocol):
    """What the safety room needs of the music playing beside a show: to stop it."""

    def stop(self) -> None: ...


@dataclass(frozen=True)
class SafetyOptions:
    """How a show is watched and how it ends, the same for `perform` and `live`."""

    hold: bool = False  # at the end, hold the rest pose with torque on (and the watchdog off)
    telemetry_hz: float = 10.0  # position reads a second
    health_hz: float = 6.0  # errors, watchdog and temperature each get a third of these reads
    max_failures: int = 3  # telemetry reads failing in a row before it is a safety stop
    watchdog_20ms: int = round(WATCHDOG_S / WATCHDOG_UNIT_S)  # the Bus Watchdog (profiled streaming arms it
    # for its longest gap)
    following_bound_deg: float = 20.0  # a joint this far outside its recent goals ... (supervision.py)
    following_time_s: float = 0.5  # ... for this long in a row is a safety stop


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
    longest_silence_ms: float = 0.0  # the longest gap between two packets the controller sent (watchdog armed)
    duration_s: float = 0.0
    start_ramp_s: float = 0.0
    ended: str = END_OF_SONG
    telemetry_t_s: list[float] = field(default_factory=list)
    telemetry_ticks: list[list[int]] = field(default_factory=list)
    telemetry_goal_ticks: list[list[int]] = field(default_factory=list)  # the goal last written before each read
    comm_error_t_s: list[float] = field(default_factory=list)  # when each comm error was (s of the performance)
    performance_start: float = 0.0  # monotonic time of trajectory time 0
    compensation: str = "none"  # how the goals made up for the servos' tracking (robot/rig/feedforward.py)
    speed_limited_frames: int = 0  # on a shared timeline: frames held to the speed limits (a faster tempo)
    dropped_frames: int = 0  # frames never written because a later one was already due (the loop fell behind)
    speed_guarded_writes: int = 0  # goals the last write's guard held to a joint's speed limit (driver.py)
    worst_following_deg: float = 0.0  # the largest following error seen (supervision.py)
    realtime: str = "none"  # the control loop's scheduling (robot/realtime.py), e.g. "SCHED_FIFO 5, memory locked"

    def as_dict(self) -> dict:
        """Every figure, and the last good state: the last positions read (ticks, rig joint order) and
        when (s of the performance) — after a safety stop, where the robot was."""
        out = {k: v for k, v in self.__dict__.items() if not k.startswith("telemetry")}
        out["comm_error_t_s"] = [round(t, 3) for t in self.comm_error_t_s]
        out["last_telemetry"] = ({"t_s": round(self.telemetry_t_s[-1], 3), "ticks": self.telemetry_ticks[-1]}
                                 if self.telemetry_t_s else None)
        return out


def ramp_frames(rig: Rig, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Frames (m, J) in ticks from start to end at the rig's control rate, with a smoothstep, slow enough
    for every joint."""
    degrees = ticks_to_degrees(np.abs(np.asarray(end) - np.asarray(start)))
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




@dataclass
class Guard:
    """A show in progress, guarded: every write limit- and speed-checked, every read watched. It started
    at `start_ticks`; `position` is the goal last written, where the ramp to rest starts. The loop
    (robot/safety/loop.py) writes through `write` and reads through `telemetry`."""

    bus: DynamixelBus
    options: SafetyOptions
    report: PerformanceReport
    stop: threading.Event
    start_ticks: np.ndarray
    position: np.ndarray
    failures: int = 0  # telemetry reads failed in a row
    now: Callable[[], float] = time.monotonic
    moved: bool = False  # a frame other than the start pose was written
    watch: FollowingWatch | None = None
    realtime: Realtime | None = None  # the show's thread's scheduling (robot/realtime.py)

    def __post_init__(self) -> None:
        self.watch = following_watch(self.bus.rig, self.options)

    @property
    def spin_s(self) -> float:
        """How long before a deadline the show's thread stops sleeping and spins (s): far less under
        SCHED_FIFO, whose sleeps wake on time."""
        return REALTIME_SPIN_S if self.realtime is not None and self.realtime.priority else SPIN_S

    def ramp_to(self, goal: np.ndarray, clock: DeadlineClock) -> bool:
        """Ramp from the start pose to `goal` (ticks), one frame a control period; the clock starts now
        (the servos are ready: however long start-up took, no frame is overdue). False when a stop
        request — any since the show was asked for — ended it early (`position` is where it got to)."""
        frames = ramp_frames(self.bus.rig, self.start_ticks, goal)
        self.report.start_ramp_s = len(frames) / self.bus.rig.control_hz
        clock.restart(CLOCK_LEAD_S)
        clock.spin_s = self.spin_s
        reached = run_ramp(self.bus, frames, 1.0 / self.bus.rig.control_hz, clock, self.stop, since=-1,
                           watch=self.watch)
        self.moved = self.moved or reached > 0
        self.position = frames[max(reached - 1, 0)]
        return reached == len(frames)

    def write(self, goal: Sequence[int], profile: tuple[Sequence[int], Sequence[int]] | None = None) -> None:
        """Write one goal (ticks, rig joint order), limit-checked; with `profile`, its profile first."""
        self.bus.write_goals(goal, profile=profile)
        self.position = self.bus.last_goal.copy()  # (what the guard let through)
        self.moved = True
        self.watch.commanded(self.now(), self.position)
        self.report.commands += 1

    def telemetry(self, frame: int, clock: DeadlineClock, offset_s: float, every_command: bool = False) -> None:
        """At frame `frame` of the control rate: positions at the telemetry rate, the servos' health at
        the health rate (`every_command`: both now). `offset_s`: the show's time 0 on `clock`."""
        rate = self.bus.rig.control_hz
        health = every_command or frame % max(1, round(rate / self.options.health_hz)) == 0
        positions = every_command or frame % max(1, round(rate / self.options.telemetry_hz)) == 0
        if health or positions:
            self.failures = read_telemetry(self.bus, self.report, clock, offset_s, self.failures, self.options,
                                           check_health=health, watch=self.watch, positions=positions)


def following_watch(rig: Rig, options: SafetyOptions) -> FollowingWatch:
    """The following-error watch with the options' bound and time."""
    return FollowingWatch(rig, options.following_bound_deg, options.following_time_s)


@contextlib.contextmanager
def safe_show(bus: DynamixelBus, report: PerformanceReport, options: SafetyOptions = SafetyOptions(),
              stop: threading.Event | None = None, music: Music | None = None, profiled: bool = False,
              watchdog_20ms: int | None = None, now: Callable[[], float] = time.monotonic) -> Iterator[Guard]:
    """The one way a show runs on the bus. Before: verify, configure (`profiled`: the servos' own
    profiles), refuse a servo outside its limits, hold the present pose, torque on, arm the watchdog
    (`watchdog_20ms`, or the options'). After the body: from `Guard.position` ramp to rest, verify the
    robot is there, torque off (or hold), music off. On an exception in the body: `stopping_safely`."""
    stop = stop if stop is not None else StopRequest()
    present = start_safely(bus, profiled=profiled, stop=stop)
    watchdog = watchdog_20ms or options.watchdog_20ms
    bus.arm_watchdog(watchdog)
    with collector_kept_short(), realtime_thread(now is time.monotonic) as realtime, \
            stopping_safely(bus, music, report, watchdog):
        report.realtime = realtime.describe()
        guard = Guard(bus, options, report, stop, present, present.copy(), now=now, realtime=realtime)
        yield guard
        report.speed_guarded_writes = bus.speed_guarded_writes
        report.worst_following_deg = round(guard.watch.worst_deg, 1)
        if not guard.moved:  # stopped before the robot moved: it stays where it stands, limp
            report.ended = f"{stop_reason(stop)} before the robot moved"
            bus.torque_off_confirmed()
            if music is not None:
                music.stop()
            _bus_figures(report, bus, bus.longest_silence_s)
            return
        position = guard.position
        if profiled:  # the ramp to rest streams dense frames: the servos' own profiles off first
            position = bus.present_ticks()
            bus.configure(profiled=False)
            bus.write_goals(position, hold=True)
            bus.torque(True)
        stop_at_rest(bus, np.asarray(position), options.hold, stop, now, guard.watch)
        if music is not None:  # after the ramp: the song's last messages are out by then
            music.stop()
        _bus_figures(report, bus, bus.longest_silence_s)


def start_safely(bus: DynamixelBus, profiled: bool = False, stop: threading.Event | None = None) -> np.ndarray:
    """Verify and configure the rig, refuse a servo outside its limits, hold the present pose and turn
    torque on (not when a stop was asked for meanwhile: the robot is left as it stands); returns the
    present position (ticks per rig joint)."""
    bus.verify()
    bus.configure(profiled=profiled)
    present = bus.present_ticks()
    for joint, tick in zip(bus.rig.joints, present, strict=True):
        low, high = joint.tick_limits()
        if not low <= tick <= high:
            raise BusError(f"servo {joint.servo_id} ({joint.name}) is at {joint.from_ticks(tick) * 57.2958:.1f}°, "
                           f"outside its limits {joint.min_deg:g}…{joint.max_deg:g}°: move it inside by hand and retry")
    bus.write_goals(present, hold=True)
    if not stop_count(stop):
        bus.torque(True)
    return present


def run_ramp(bus: DynamixelBus, frames: np.ndarray, dt: float, clock: DeadlineClock,
             stop: threading.Event | None = None, since: int | None = None, watch: FollowingWatch | None = None) -> int:
    """Write ramp frames one period apart from the clock's start, reading the servos' state (errors,
    watchdog, torque) STATE_CHECK_HZ times a second; stops early when more than `since` stops (default:
    the count now; -1: any stop, a gentle one too) have been asked for. Returns how many frames were
    written. A frame the machine made late (a stall) moves the rest of the ramp on by that much: frames
    are never written back to back to catch up, so the ramp is never faster than planned. With `watch`,
    the positions are read at each state check too and must follow the ramp (a joint blocked or limp
    in a ramp is a safety stop there as in the song)."""
    since = stop_count(stop) if since is None else since
    check_every = max(1, round(1.0 / (STATE_CHECK_HZ * dt)))
    for k, goal in enumerate(frames):
        if stop is not None and stop.is_set() and stop_count(stop) > since:
            return k
        late = clock.wait_until(k * dt)
        if late > dt:
            clock.start += late
        bus.write_goals(goal)
        if watch is not None:
            watch.commanded(clock.now(), bus.last_goal.copy())
        if k % check_every == check_every - 1:
            present = check_servo_state(bus, positions=watch is not None)
            if watch is not None and present is not None:
                watch.check(clock.now(), present)
    return len(frames)


def stop_at_rest(bus: DynamixelBus, position: np.ndarray, hold: bool, stop: threading.Event | None = None,
                 now: Callable[[], float] = time.monotonic, watch: FollowingWatch | None = None) -> None:
    """The safe stop: check the servos can move, ramp from `position` (ticks) to the rest pose, check
    again, verify every joint arrived, then torque off (read back) or hold. A further stop request
    during the ramp turns torque off where the robot is. Raises PerformanceStopped when the robot did
    not end at rest."""
    rig = bus.rig
    since = stop_count(stop)
    check_servo_state(bus)  # a stopped servo would ignore the ramp
    frames = ramp_frames(rig, position, rig.rest_ticks())
    watch = watch or following_watch(rig, SafetyOptions())
    if run_ramp(bus, frames, 1.0 / rig.control_hz, DeadlineClock(now(), now), stop, since, watch) < len(frames):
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
    rest = bus.rig.rest_ticks()
    tolerance = np.array([degrees_to_ticks(REST_TOLERANCE_DEG)] * len(rest))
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
        degrees = ticks_to_degrees(off[worst])
        raise PerformanceStopped(f"servo {joint.servo_id} ({joint.name}) ended {degrees:.1f}° from its rest pose: "
                                 "the robot did not reach rest")


def check_servo_state(bus: DynamixelBus, attempts: int = STATE_READ_ATTEMPTS,
                      positions: bool = False) -> np.ndarray | None:
    """Read every servo's state (torque, Hardware Error Status) and Bus Watchdog; raise PerformanceStopped
    for an error or torque off and WatchdogTripped for a tripped watchdog. A read that fails after the
    driver's own tries is made again, up to `attempts` times (each read is an instruction, so the servos'
    watchdog stays fed): a reply lost or late on a busy machine is not a stop, a servo silent through all
    of them is (BusError). With `positions`, the present positions too (ticks; None when only they could
    not be read: the state checks are what call a servo silent)."""
    for attempt in range(attempts):
        try:
            states, watchdog = bus.servo_states(), bus.read_items(BUS_WATCHDOG, 1)
            break
        except LinkLost:
            raise
        except BusError:
            if attempt == attempts - 1:
                raise
    _raise_for_states(bus, states)
    _raise_for_watchdog(bus, watchdog)
    if not positions:
        return None
    try:
        return bus.present_ticks()
    except LinkLost:
        raise
    except BusError:
        return None


def _raise_for_states(bus: DynamixelBus, states: dict[int, ServoState]) -> None:
    """A hardware error, or torque found off (another program switched it off, or the servo rebooted —
    a brown-out): a safety stop."""
    for sid, state in states.items():
        if state.hardware_error:
            raise PerformanceStopped(f"servo {sid} ({_name(bus, sid)}): hardware error: "
                                     f"{describe_hardware_error(state.hardware_error)}")
    for sid, state in states.items():
        if not state.torque:
            raise PerformanceStopped(f"servo {sid} ({_name(bus, sid)}): torque is off mid-show (another program "
                                     "switched it off, or the servo rebooted: a brown-out?)")


def _raise_for_watchdog(bus: DynamixelBus, watchdog: dict[int, int]) -> None:
    tripped = [sid for sid, v in watchdog.items() if v == WATCHDOG_TRIPPED]
    if tripped:
        raise WatchdogTripped(f"servo {tripped[0]} ({_name(bus, tripped[0])}): bus watchdog tripped "
                              f"(the controller fell silent for too long; its longest silence on the bus was "
                              f"{bus.longest_silence_s * 1000:.0f} ms)")


@contextlib.contextmanager
def stopping_safely(bus: DynamixelBus, music: Music | None = None, report: PerformanceReport | None = None,
                    watchdog_20ms: int = SafetyOptions.watchdog_20ms):
    """On any exception inside: a watchdog trip is recovered (cleared, ramp to rest from where the servos
    stopped, torque off); anything else turns torque off at once (and music off). Then it is raised — a
    bus failure as PerformanceStopped (exit code 3) — with `report` (its `ended` says why) attached."""
    try:
        yield
    except WatchdogTripped as exc:
        silence_s = bus.longest_silence_s  # before the recovery re-arms the watchdog
        _recover_to_rest(bus, music, watchdog_20ms)
        raise _with_report(exc, report, bus, silence_s) from None
    except (PerformanceStopped, BusError) as exc:
        silence_s = bus.longest_silence_s
        _emergency_stop(bus, music)
        stopped = exc if isinstance(exc, PerformanceStopped) else PerformanceStopped(str(exc))
        raise _with_report(stopped, report, bus, silence_s) from None
    except BaseException:
        _emergency_stop(bus, music)
        raise


def _with_report(exc: PerformanceStopped, report: PerformanceReport | None, bus: DynamixelBus,
                 silence_s: float) -> PerformanceStopped:
    if report is not None:
        report.ended = f"{SAFETY_STOP}: {exc}"
        _bus_figures(report, bus, silence_s)
        exc.report = report
    return exc


def _bus_figures(report: PerformanceReport, bus: DynamixelBus, silence_s: float) -> None:
    """What the bus saw of the show, into its report: bytes written, the longest silence (`silence_s`)."""
    report.bytes_written = bus.bytes_written
    report.longest_silence_ms = round(silence_s * 1000.0, 1)


def _recover_to_rest(bus: DynamixelBus, music: Music | None, watchdog_20ms: int) -> None:
    """After a watchdog trip: clear it, hold where the servos stopped, ramp to rest, torque off. If that
    fails too, torque off at once. Never raises."""
    if music is not None:
        music.stop()
    try:
        bus.arm_watchdog(0)  # clears the trip: goals are accepted again
        present = bus.present_ticks()
        bus.write_goals(present, hold=True)
        bus.arm_watchdog(watchdog_20ms)
        stop_at_rest(bus, present, hold=False)
    except Exception:  # noqa: BLE001 - the gentle way failed: the hard way
        _emergency_stop(bus, None)


def read_telemetry(bus: DynamixelBus, report: PerformanceReport, clock: DeadlineClock, offset: float, failures: int,
                   options: SafetyOptions, check_health: bool, watch: FollowingWatch | None = None,
                   positions: bool = True) -> int:
    """Read positions (checked against the goals by `watch`) and/or (`check_health`), in turn, the servos'
    state (errors, torque), watchdog and temperature; returns consecutive failures."""
    try:
        present = bus.present_ticks() if positions else None
        if present is not None:
            report.telemetry_t_s.append(clock.elapsed() - offset)
            report.telemetry_ticks.append([int(t) for t in present])
            goal = bus.last_goal if bus.last_goal is not None else present
            report.telemetry_goal_ticks.append([int(t) for t in goal])
        if watch is not None and present is not None:
            try:
                watch.check(clock.now(), present)
            except PerformanceStopped:  # a servo that says why (a hardware error, torque off) is named so
                with contextlib.suppress(BusError):
                    states = bus.servo_states()
                    _raise_for_states(bus, states)
                raise
        if check_health:  # one small read per health tick, in turn: state, watchdog, temperature
            report.health_checks += 1
            item = report.health_checks % 3
            if item == 0:
                _raise_for_states(bus, bus.servo_states())
            elif item == 1:
                _raise_for_watchdog(bus, bus.read_items(BUS_WATCHDOG, 1))
            else:
                for sid, temp in bus.temperatures().items():
                    report.max_temperature_c[sid] = max(temp, report.max_temperature_c.get(sid, 0))
        return 0
    except BusError as exc:
        if isinstance(exc, LinkLost):  # the link is gone: no retry
            raise
        report.comm_errors += 1
        report.comm_error_t_s.append(clock.elapsed() - offset)
        if failures + 1 >= options.max_failures:
            raise PerformanceStopped(f"{exc} — {failures + 1} telemetry reads in a row failed") from None
        return failures + 1


def _name(bus: DynamixelBus, servo_id: int) -> str:
    return next((j.name for j in bus.rig.joints if j.servo_id == servo_id), "?")


def _emergency_stop(bus: DynamixelBus, music: Music | None) -> None:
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
