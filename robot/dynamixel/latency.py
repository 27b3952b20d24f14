"""Measuring the rig's latency: from a Goal Position write to the first movement the servo reports.

Small safe steps (`STEP_DEG`, toward the middle of each joint's range, at most a tenth of it) with
the joint held; Present Position polled as fast as the bus allows. Latency of one step = the time
from the write's return to the first read showing the joint ≥ `MOVED_TICKS` away, minus half a read
(the move happened, on average, half a read before we saw it). The rig's figure is the median.
"""

from __future__ import annotations

import contextlib
import re
import statistics
import time
from pathlib import Path

from robot.dynamixel.driver import GOAL_POSITION, PRESENT_POSITION, BusError, DynamixelBus
from robot.rig import CALIBRATION_DIR

STEP_DEG = 3.0
MOVED_TICKS = 2
STEPS = 5
TIMEOUT_S = 0.5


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


def rig_latency_ms(results: dict[str, list[float]]) -> float:
    return float(statistics.median(v for values in results.values() for v in values))


def write_latency(rig_path: Path, latency_ms: float) -> Path:
    """Set `latency_ms` in the rig file's [bus] table, keeping the rest of the file and its comments.
    A default rig (shipped with the package) is copied to ./calibration/ first."""
    text = rig_path.read_text(encoding="utf-8")
    target = rig_path
    packaged = rig_path.resolve().parent == CALIBRATION_DIR.resolve()
    if packaged and Path("calibration").resolve() != CALIBRATION_DIR.resolve():
        target = Path("calibration") / rig_path.name
        target.parent.mkdir(exist_ok=True)
    line = f"latency_ms = {latency_ms:.1f}"
    if re.search(r"(?m)^latency_ms\s*=.*$", text):
        text = re.sub(r"(?m)^latency_ms\s*=\s*[0-9.eE+-]+", line, text, count=1)
    else:
        text = re.sub(r"(?m)^\[bus\]\s*$", "[bus]\n" + line, text, count=1)
    target.write_text(text, encoding="utf-8")
    return target


