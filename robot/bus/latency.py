"""Measuring the rig's latency: from a Goal Position write to the first movement the servo reports, and
how far each joint's shaft trails a moving goal.

Latency: small safe steps (`STEP_DEG`, toward the middle of each joint's range, at most a tenth of it)
with the joint held; Present Position polled as fast as the bus allows. Latency of one step = the time
from the write's return to the first read showing the joint ≥ `MOVED_TICKS` away, minus half a read
(the move happened, on average, half a read before we saw it). The rig's figure is the median.

Tracking lag: each joint in turn follows ramps of goals streamed at the rig's control rate (as a
performance streams them) at two speeds (`RAMP_SPEED_SHARES` of its limit), out toward the middle of its
range and back, over at most `RAMP_DEG`; after the first `RAMP_SETTLE_S` the shaft trails the goal by a
steady distance (the median of both directions: gravity makes them differ). That distance grows with the
speed — a position servo under proportional control trails by about 885 / (KPP · no-load speed), 40 ms
and more on an XL430 at its default gains — and has a part that does not: the friction the P control
needs an error to overcome. A line through the two speeds gives both: the lag (ms) and the friction
offset (deg). Measured on the twin (upper-body-8): 92 ms at 15 % of the speed limit, 71 ms at 40 %,
62 ms at 80 % — a lag of 55 ms and 1.4° of friction.
"""

from __future__ import annotations

import contextlib
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomlkit

from ..deadlines import DeadlineClock
from ..dynamixel.control_table import GOAL_POSITION, PRESENT_POSITION
from ..dynamixel.models import degrees_to_ticks
from ..rig import Rig, RigError
from ..rig.identify import MODEL_EXPLAINS_DEG, LoadFit, Sweep
from ..rig.rig_file import edit_rig_file, set_joint_values, set_values
from .driver import BusError, DynamixelBus

STEP_DEG = 3.0
MOVED_TICKS = 2
STEPS = 5
TIMEOUT_S = 0.5
RAMP_SPEED_SHARES = (0.2, 0.6)  # the ramps' speeds, as shares of each joint's speed limit
RAMP_DEG = 40.0
RAMP_SETTLE_S = 0.15


def measure_latency(bus: DynamixelBus, steps: int = STEPS, now=time.monotonic) -> dict[str, list[float]]:
    """Per joint, the latency of each step in milliseconds (the servos are left at their start pose)."""
    results: dict[str, list[float]] = {}
    bus.configure(profiled=False)
    start = bus.present_ticks()
    bus.write_goals(start)
    bus.torque(True)
    try:
        for k, joint in enumerate(bus.rig.joints):
            low, high = joint.tick_limits()
            step = int(min(STEP_DEG * 4096 / 360, (high - low) / 10))
            direction = 1 if start[k] < (low + high) / 2 else -1
            results[joint.name] = []
            for n in range(steps):
                target = int(start[k] + direction * step * (1 if n % 2 == 0 else 0))
                origin = int(start[k] + direction * step * (0 if n % 2 == 0 else 1))
                bus.write(joint, GOAL_POSITION, 4, target)
                sent = now()
                while True:
                    read_start = now()
                    value = bus.read_items(PRESENT_POSITION, 4, [joint], signed=True)[joint.servo_id]
                    read_end = now()
                    if abs(value - origin) >= MOVED_TICKS:
                        results[joint.name].append(1000.0 * ((read_start + read_end) / 2 - sent))
                        break
                    if read_end - sent > TIMEOUT_S:
                        raise BusError(f"servo {joint.servo_id} ({joint.name}) did not move within "
                                       f"{TIMEOUT_S * 1000:.0f} ms of a {STEP_DEG:g}° step")
                time.sleep(0.15)  # let it settle before the next step
            bus.write(joint, GOAL_POSITION, 4, int(start[k]))
    except BaseException:
        with contextlib.suppress(Exception):  # at least send it; the first error is the one to report
            bus.torque(False)
        raise
    time.sleep(0.2)
    bus.torque_off_confirmed()
    return results


@dataclass(frozen=True)
class TrackingLag:
    """How a joint trails goals streamed along a ramp: `lag_ms` — the part that grows with speed, as a
    time — and `friction_deg`, the part that does not: the shaft stays that far behind at any speed
    (the gears' friction; the servo's P control needs that much error to overcome it)."""

    lag_ms: float
    friction_deg: float


def measure_tracking_lag(bus: DynamixelBus, now=time.monotonic, sweeps: list[Sweep] | None = None
                         ) -> dict[str, TrackingLag]:
    """Per joint, how its shaft trails goals streamed along ramps at two speeds (`RAMP_SPEED_SHARES` of its
    limit), out toward the middle of its range and back (the servos end at their start pose). The error
    e = lag · speed + friction is fitted to both speeds (each the median of both directions: gravity,
    which adds on the way up what it takes on the way down, cancels). Each ramp's steady samples are
    added to `sweeps` when given (robot/rig/identify.py fits the rig's load to them)."""
    bus.configure(profiled=False)
    start = bus.present_ticks()
    bus.write_goals(start)
    bus.torque(True)
    lags: dict[str, TrackingLag] = {}
    try:
        for k, joint in enumerate(bus.rig.joints):
            errors = {}  # speed (deg/s) → the error it trails by (deg)
            for share in RAMP_SPEED_SHARES:
                speed_dps = share * joint.max_velocity_dps
                lag_s = _ramp_lag_s(bus, k, joint, degrees_to_ticks(speed_dps), start, now, sweeps)
                if lag_s is not None:
                    errors[speed_dps] = lag_s * speed_dps
            lags[joint.name] = _fit_lag(errors)
            bus.write(joint, GOAL_POSITION, 4, int(start[k]))
            time.sleep(0.3)
    except BaseException:
        with contextlib.suppress(Exception):
            bus.torque(False)
        raise
    bus.torque_off_confirmed()
    return lags


def _ramp_lag_s(bus: DynamixelBus, k: int, joint, speed: float, start, now, sweeps: list[Sweep] | None = None
                ) -> float | None:
    """The median lag (s) of joint k behind ramps at `speed` (ticks/s), out and back; None when the ramps
    are too short to settle. Each ramp's steady samples go to `sweeps` when given."""
    pose = np.array([j.from_ticks(t) for j, t in zip(bus.rig.joints, start, strict=True)])
    low, high = joint.tick_limits()
    span = min(degrees_to_ticks(RAMP_DEG), (high - low) / 3)
    direction = 1 if start[k] < (low + high) / 2 else -1
    period = 1.0 / bus.rig.control_hz
    samples: list[float] = []
    for sign in (direction, -direction):  # out and back
        origin = float(bus.present_ticks()[k])
        duration = span / speed
        clock = DeadlineClock(now(), now)
        n = 0
        steady: list[tuple[float, int]] = []  # (time read, ticks) after the ramp settled
        while (t := (n := n + 1) * period) <= duration:
            clock.wait_until(t)
            bus.write(joint, GOAL_POSITION, 4, int(round(origin + sign * speed * t)))
            present = bus.read_items(PRESENT_POSITION, 4, [joint], signed=True)[joint.servo_id]
            seen = clock.elapsed()
            if seen > RAMP_SETTLE_S:
                samples.append((origin + sign * speed * seen - present) * sign / speed)
                steady.append((seen, present))
        if sweeps is not None and steady:
            held = pose.copy()
            held[k] = joint.from_ticks(origin)
            times, ticks = np.array(steady, dtype=np.float64).T
            sweeps.append(Sweep(k, held, times, joint.from_ticks(ticks), float(joint.from_ticks(origin)),
                                float(joint.from_ticks(origin + sign * speed) - joint.from_ticks(origin))))
        time.sleep(0.3)  # let it settle at the end of the ramp
    return statistics.median(samples) if samples else None


def _fit_lag(errors: dict[float, float]) -> TrackingLag:
    """lag and friction from (speed deg/s → error deg) at one or two speeds: a line through them; with one
    speed (or a line that makes no physical sense) all of it is lag."""
    if not errors:
        return TrackingLag(0.0, 0.0)
    speeds = sorted(errors)
    if len(speeds) >= 2:
        (v1, e1), (v2, e2) = (speeds[0], errors[speeds[0]]), (speeds[-1], errors[speeds[-1]])
        lag = (e2 - e1) / (v2 - v1)
        friction = e1 - lag * v1
        if lag > 0 and friction >= 0:
            return TrackingLag(1000.0 * lag, friction)
    v = speeds[len(speeds) // 2]
    return TrackingLag(1000.0 * max(0.0, errors[v] / v), 0.0)


def rig_latency_ms(results: dict[str, list[float]]) -> float:
    return float(statistics.median(v for values in results.values() for v in values))


def tracked_delay_s(latency_ms: float, control_hz: float) -> float:
    """How long after its write a dense goal is what the servo tracks (s): the latency and dense
    streaming's one-period profile."""
    return (latency_ms + 1000.0 / control_hz) / 1000.0


def lag_beyond(lag_ms: float, latency_ms: float, control_hz: float) -> float:
    """What a joint trails beyond the rig's latency and dense streaming's one-period profile (which
    `perform` leads by anyway), never below 0 — the joint's `tracking_lag_ms`."""
    return max(0.0, lag_ms - latency_ms - 1000.0 / control_hz)


def load_fit_line(rig: Rig, fit: LoadFit) -> str:
    """What the load's fit found and what is written, in a few lines for `calibrate --latency`."""
    was = f"friction {rig.load.friction:g}, payload_kg {rig.load.payload_kg:g}"
    lines = [f"the model's load fitted to the ramps ({fit.samples} samples): friction {fit.friction:g}, "
             f"payload_kg {fit.payload_kg:g} (the file had {was}); the model's following error is now within "
             f"{fit.rms_after_deg:.2f}° RMS of the robot's (with the file's values: {fit.rms_before_deg:.2f}°)"]
    if fit.explains:
        lines.append(f'compensation = "model" (written): within {MODEL_EXPLAINS_DEG:g}°, the model explains this '
                     "robot; perform sends each goal the torque its motion needs")
    else:
        lines.append(f"compensation unchanged: the model misses this robot by more than {MODEL_EXPLAINS_DEG:g}° "
                     "RMS (weigh the links into [physics], or keep `lag`)")
    return "\n".join(lines)


def write_latency(rig_path: Path, latency_ms: float, tracking_lags: dict[str, TrackingLag] | None = None,
                  load: LoadFit | None = None) -> Path:
    """Set `latency_ms` in the rig file's [bus] table and each joint's `tracking_lag_ms` (what it trails
    beyond latency and profile: `lag_beyond`) and `friction_offset_deg`; with a `load` fit, [physics]
    `friction` and `payload_kg`, and `compensation = "model"` when the fitted model explains the robot
    (robot.rig.rig_file: comments kept, validated, atomic). A default rig is refused: copy it first."""
    def edit(document) -> None:
        if "bus" not in document:
            raise RigError(f"{rig_path}: no [bus] table")
        set_values(document["bus"], {"latency_ms": round(float(latency_ms), 1)})
        if load is not None:
            if "physics" not in document:
                document.add("physics", tomlkit.table())
            set_values(document["physics"], {"friction": load.friction, "payload_kg": load.payload_kg})
            if load.explains:
                set_values(document["bus"], {"compensation": "model"})
        for name, lag in (tracking_lags or {}).items():
            set_joint_values(document, name, {"tracking_lag_ms": round(lag.lag_ms, 1),
                                              "friction_offset_deg": round(lag.friction_deg, 2)}, str(rig_path))

    rig = edit_rig_file(rig_path, edit)
    if abs(rig.latency_ms - round(latency_ms, 1)) > 1e-9:  # read back: the file says what we printed
        raise RigError(f"{rig_path}: latency_ms reads back as {rig.latency_ms:g}, not {latency_ms:.1f}")
    return rig_path
