"""Why a show stops: a safety stop (exit code 3, with the report of the part performed) or a stop asked
for by Ctrl-C / SIGTERM."""

from __future__ import annotations

import threading
import time
from typing import Final

from midi_dancer.errors import EXIT_SAFETY_STOP, MidiDancerError

# How a show ended (the report's `ended`); a safety stop is "safety stop: <why>".
END_OF_SONG: Final = "end of song"
STOPPED: Final = "stopped (Ctrl-C / SIGTERM)"
STOPPED_IN_START_RAMP: Final = f"{STOPPED} during the start ramp"  # (or another stop_reason, with this tail)
INPUT_GONE: Final = "the MIDI input disappeared"
TIME_UP: Final = "time is up (--duration)"
END_OF_INPUT: Final = "end of input"
SAFETY_STOP: Final = "safety stop"
SIGNAL_CHECK_S = 0.2  # `StopRequest.wait` wakes this often, so that the main thread runs a signal's handler


class PerformanceStopped(MidiDancerError):
    """The performance was stopped for safety (hardware error, silent servo, watchdog, lost link, not at
    rest at the end): exit code 3. `report` is the report of the part performed, when there is one."""

    exit_code = EXIT_SAFETY_STOP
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
        self.reason: str | None = None  # how the show's report says it ended (default: STOPPED)

    def wait(self, timeout: float | None = None) -> bool:
        """As `threading.Event.wait`, in slices of at most SIGNAL_CHECK_S: a signal that lands just as the
        main thread goes to sleep does not wake a CPython lock, and its handler (the one that sets this
        stop) would wait for the wait's end — forever without a timeout (`sim` ignored SIGTERM that way
        about one time in ten with its serving thread at SCHED_FIFO)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = SIGNAL_CHECK_S if deadline is None else min(SIGNAL_CHECK_S, deadline - time.monotonic())
            if left <= 0:
                return self.is_set()
            if super().wait(left):
                return True

    def request(self, reason: str | None = None) -> None:
        self.count += 1
        self.reason = self.reason or reason
        self.set()

    def ask(self, reason: str) -> None:
        """A gentle stop (a desk's cue, another rig's stop): the show ramps to rest; it does not count as a
        further stop, so a ramp to rest already under way goes on (never torque off where it is)."""
        self.reason = self.reason or reason
        self.set()


def stop_reason(stop: threading.Event | None) -> str:
    """How a show stopped by `stop` ended, for its report: the reason it was asked for with (a desk's cue,
    another rig's stop), else STOPPED (Ctrl-C / SIGTERM)."""
    return getattr(stop, "reason", None) or STOPPED


def stop_count(stop: threading.Event | None) -> int:
    """How many stops were asked for (0 or 1 for a plain Event)."""
    return getattr(stop, "count", int(stop is not None and stop.is_set()))
