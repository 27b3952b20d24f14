"""A show performed in lock-step with its simulator: the real perform path — the SDK, the driver, the
safety guard, the loop's deadlines — on simulated time, so a test's verdict does not depend on how busy
the machine is.

The simulator runs in this process behind a `LockstepSerial` (a LoopbackSerial whose replies are there
the moment they have crossed the simulated wire: a read that waits for one moves the clock on to it). The
show's thread sees a `LockstepClock`: `time.monotonic`, `time.perf_counter` and `time.sleep` are that
clock's on the show's thread only (every other thread keeps the real ones), and perform gets its `now`.
Sleeping moves the clock on at once; computing takes no simulated time. So the servos see goals exactly
when the schedule says, plus the wire's time, whatever the machine is doing.

    report, figures = lockstep_show(rig, trajectory, key_times_s, beat_times_s, PerformOptions(), physics=True)

Used by tests (tests/test_lockstep.py); the real-time path (a simulator in its own process on a pty) is
what `perform --sim` runs.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

import numpy as np
from dynamixel_sdk import PortHandler
from midi_dancer.robot.bus.driver import DynamixelBus
from midi_dancer.robot.perform.analysis import analyse_recording
from midi_dancer.robot.perform.performer import PerformOptions, perform
from midi_dancer.robot.rig import Rig
from midi_dancer.robot.rig.trajectory import JointTrajectory
from midi_dancer.robot.safety.guard import PerformanceReport
from midi_dancer.robot.sim.record import Recorder
from midi_dancer.robot.sim.server import LoopbackSerial, simulated_bus

SPIN_STEP_S = 0.0001  # a sleep of 0 (the last stretch before a deadline is spun) moves the clock this much


class LockstepClock:
    """Simulated seconds for one thread: `now()` reads them, `sleep(s)` moves them on at once."""

    def __init__(self, start_s: float = 1000.0) -> None:
        self.t = start_s

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(float(seconds), SPIN_STEP_S)

    def until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)


class LockstepSerial(LoopbackSerial):
    """The simulator's port on the lock-step clock: a reply not yet across the wire is waited for by moving
    the clock to the moment it is (a reply that never comes — a fault — leaves the clock where it is)."""

    def __init__(self, sim, clock: LockstepClock, baudrate: int) -> None:
        self.lockstep = clock
        super().__init__(sim, baudrate, clock.now)

    def read(self, size: int = 1) -> bytes:
        self._wait_for_reply()
        return super().read(size)

    @property
    def in_waiting(self) -> int:
        self._wait_for_reply()
        return super().in_waiting

    def _wait_for_reply(self) -> None:
        if self._pending:  # (a ns past it: the clock's float sum must not fall a hair short)
            self.lockstep.until(self._start + self._pending[0][0] + 1e-9)


@contextlib.contextmanager
def on_clock(clock: LockstepClock) -> Iterator[None]:
    """`time.monotonic`, `time.perf_counter` and `time.sleep` read and move `clock` on this thread."""
    owner, active = threading.get_ident(), [True]
    real = time.monotonic, time.perf_counter, time.sleep

    def mine() -> bool:  # (after the show, a reference kept to these is the real clock again)
        return active[0] and threading.get_ident() == owner

    time.monotonic = lambda: clock.now() if mine() else real[0]()
    time.perf_counter = lambda: clock.now() if mine() else real[1]()
    time.sleep = lambda s: clock.sleep(s) if mine() else real[2](s)
    try:
        yield
    finally:
        active[0] = False
        time.monotonic, time.perf_counter, time.sleep = real


def lockstep_show(rig: Rig, trajectory: JointTrajectory, key_times_s: np.ndarray, beat_times_s: np.ndarray,
                  options: PerformOptions | None = None, physics: bool = False,
                  variant: int | None = None) -> tuple[PerformanceReport, dict]:
    """`perform` of `trajectory` on a simulated rig (its physical twin with `physics`, drawn from seed
    `variant`) in lock-step; the report and the figures `perform --sim --report` gives (fidelity, bus
    load, beat arrival: robot/perform/analysis.py)."""
    clock = LockstepClock()
    sim_started_at = clock.now()  # (the simulator's time 0: the port below starts its clock here)
    sim = simulated_bus(rig, physics, variant, recorder=Recorder())
    serial = LockstepSerial(sim, clock, rig.baud)
    port = PortHandler(f"lockstep:{rig.name}")
    serial.attach(port)
    bus = DynamixelBus.open(rig, port=port)
    try:
        with on_clock(clock):
            report = perform(bus, trajectory, key_times_s, options or PerformOptions(), now=clock.now)
    finally:
        bus.close()
    figures = analyse_recording(rig, trajectory, np.asarray(beat_times_s), sim.recorder.arrays(), report,
                                sim_started_at)
    return report, figures
