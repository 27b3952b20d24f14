"""Absolute deadlines on one monotonic clock: late frames are counted, never accumulated as drift; and
no pause of the garbage collector long enough to miss them (`collector_kept_short`)."""

from __future__ import annotations

import contextlib
import gc
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

_SHOWS = [0]  # shows running under collector_kept_short, in this process
_SHOWS_LOCK = threading.Lock()
SPIN_S = 0.0015  # the last stretch before a deadline is spun, not slept (sleep overshoots ~0.1–1 ms)
REALTIME_SPIN_S = 0.0002  # as much under SCHED_FIFO (robot/realtime.py: sleep overshoots < 0.05 ms beside load)


@dataclass
class DeadlineClock:
    """Deadlines `start + t` for any schedule time t (seconds); `lateness` records how late each one was."""

    start: float
    now: Callable[[], float] = time.monotonic
    lateness: list[float] = field(default_factory=list)
    overrun_s: float = 0.01  # later than this counts as an overrun
    spin_s: float = SPIN_S  # the last stretch before a deadline spun, not slept (s)

    def wait_until(self, t: float) -> float:
        """Sleep until schedule time t; returns how late we woke (s, ≥ 0) and records it."""
        deadline = self.start + t
        while True:
            remaining = deadline - self.now()
            if remaining <= 0:
                break
            time.sleep(remaining - self.spin_s if remaining > self.spin_s * 2 else 0)
        late = self.now() - deadline
        self.lateness.append(late)
        return late

    def restart(self, lead_s: float = 0.0) -> None:
        """Schedule time 0 is `lead_s` from now (what happened before on this clock no longer counts)."""
        self.start = self.now() + lead_s
        self.lateness.clear()

    def elapsed(self) -> float:
        return self.now() - self.start

    @property
    def overruns(self) -> int:
        return int(sum(late > self.overrun_s for late in self.lateness))


@contextlib.contextmanager
def collector_kept_short() -> Iterator[None]:
    """Meanwhile, Python's cyclic garbage collector leaves alone every object made before (`gc.freeze`).

    A full collection stops every thread of the process while it scans all objects: in a process that
    has planned a song, loaded MuJoCo or run a test suite that is 100–300 ms (measured: 110–140 ms with
    150 000 objects in the test run, 370 ms with two million) — longer than a Bus Watchdog's 200 ms, so
    the servos stopped mid-song with the controller "silent". The show's own objects are still
    collected as usual; the frozen ones go back to the collector after the last show ends (several
    rigs' shows run side by side on their own threads: the first to end must not unfreeze the others')."""
    with _SHOWS_LOCK:
        _SHOWS[0] += 1
        gc.freeze()
    try:
        yield
    finally:
        with _SHOWS_LOCK:
            _SHOWS[0] -= 1
            if _SHOWS[0] == 0:
                gc.unfreeze()
