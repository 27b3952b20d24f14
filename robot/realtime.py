"""Real-time scheduling for the threads that keep a show's time — the control loop and the simulator
serving a dry run — asked for the way JACK and audio software ask: the calling thread at SCHED_FIFO (it
runs before every ordinary process of the machine: a DAW's editor, a browser, a video call, a build),
and the process's memory locked (a page the loop needs is never paged out mid-show). Through the user's
own limits — RLIMIT_RTPRIO and RLIMIT_MEMLOCK, e.g. the `audio` group's in /etc/security/limits.d/ — so
no root is needed; refused, the show runs as before and its report says why (docs/performing.md,
"Real-time on a laptop").

The priority is low (5 of 1–99): above every ordinary process, below the audio servers (JACK's clients
run at 10 and up, PipeWire's data threads at 20 or more), so the sound never glitches for the robot.
Memory is locked as it is touched (`MCL_ONFAULT`): resident pages stay, nothing is faulted in up front
(a plain `mlockall` makes every mapping resident: ×3 the memory of a planned song's process).
`MIDI_DANCER_REALTIME=0` in the environment turns all of it off.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import resource
import threading
from collections.abc import Iterator
from dataclasses import dataclass

PRIORITY = 5  # SCHED_FIFO priority (1–99) of the control loop and of the simulator's serving thread
OFF_VARIABLE = "MIDI_DANCER_REALTIME"  # "0" (or "off", "no") in the environment: no real-time at all
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
_CAP_IPC_LOCK, _CAP_SYS_NICE = 14, 23
_REFUSED = "(refused: "  # in `Realtime.describe()`: what follows was not granted, and why
_LOCKS = [0]  # threads holding the memory lock in this process
_LOCKS_LOCK = threading.Lock()


@dataclass(frozen=True)
class Realtime:
    """What the calling thread got: `priority` under SCHED_FIFO (0: none), whether the process's memory
    is locked, and `refused`: why not all of it (None when it was all granted, or turned off)."""

    priority: int
    memory_locked: bool
    refused: str | None = None

    def describe(self) -> str:
        """One phrase for the report, e.g. 'SCHED_FIFO 5, memory locked'."""
        if self.refused == "off":
            return f"off ({OFF_VARIABLE}=0)"
        if self.refused == "not asked for":
            return "none (not asked for)"
        granted = [f"SCHED_FIFO {self.priority}"] if self.priority else []
        granted += ["memory locked"] if self.memory_locked else []
        said = ", ".join(granted) or "none"
        return said if self.refused is None else f"{said} {_REFUSED}{self.refused})"


def refusal(described: str) -> str | None:
    """What a `Realtime.describe()` phrase (as a report keeps it) says was refused, or None."""
    return described.partition(_REFUSED)[2].removesuffix(")") or None


def turned_off() -> bool:
    """The user said no real-time (MIDI_DANCER_REALTIME=0/off/no)."""
    return os.environ.get(OFF_VARIABLE, "").strip().lower() in ("0", "off", "no", "false")


def _capable(bit: int) -> bool:
    """The process holds Linux capability `bit` (CAP_SYS_NICE, CAP_IPC_LOCK: root has both)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> bit & 1)
    except OSError:
        pass
    return False


def _rlimit_reaches(limit: int, wanted: int) -> bool:
    """The soft `limit` (a resource.RLIMIT_*) allows `wanted`, raising it to the hard limit if needed."""
    infinity = resource.RLIM_INFINITY  # -1 here: it compares below every finite limit

    def reaches(value: int) -> bool:
        return value == infinity or (wanted != infinity and value >= wanted)

    soft, hard = resource.getrlimit(limit)
    if reaches(soft):
        return True
    if reaches(hard):
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(limit, (hard, hard))
            return True
    return False


def _fifo(priority: int) -> str | None:
    """The calling thread at SCHED_FIFO `priority`; None, or why it was refused."""
    if not hasattr(os, "sched_setscheduler"):
        return "this system has no SCHED_FIFO"
    if not _capable(_CAP_SYS_NICE) and not _rlimit_reaches(resource.RLIMIT_RTPRIO, priority):
        return f"no rtprio for this user (ulimit -r is {resource.getrlimit(resource.RLIMIT_RTPRIO)[0]})"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"SCHED_FIFO: {exc.strerror}"
    return None


def _lock_memory() -> str | None:
    """The process's memory locked as touched (counted: the last thread to leave unlocks); None, or why
    it was refused. Only with no memory-lock limit (or the capability): under a finite one, a locked
    process's next allocation past it would fail mid-show."""
    with _LOCKS_LOCK:
        if _LOCKS[0]:
            _LOCKS[0] += 1
            return None
        if not _capable(_CAP_IPC_LOCK) and not _rlimit_reaches(resource.RLIMIT_MEMLOCK, resource.RLIM_INFINITY):
            return f"memlock limit {resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] // 1024} KiB, not unlimited"
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
            return f"mlockall: {os.strerror(ctypes.get_errno())}"
        _LOCKS[0] = 1
        return None


def _unlock_memory() -> None:
    with _LOCKS_LOCK:
        _LOCKS[0] -= 1
        if _LOCKS[0] == 0:
            ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).munlockall()


@contextlib.contextmanager
def realtime_thread(wanted: bool = True, priority: int = PRIORITY) -> Iterator[Realtime]:
    """Meanwhile, the calling thread runs at SCHED_FIFO `priority` and the process's memory is locked,
    as far as the user's limits allow (module docstring), unless not `wanted` (a show on a test's fake
    clock); after, the thread's own policy is back, and the memory is unlocked once no other such
    thread runs."""
    if not wanted or turned_off():
        yield Realtime(0, False, "off" if wanted else "not asked for")
        return
    own = (os.sched_getscheduler(0), os.sched_getparam(0)) if hasattr(os, "sched_getscheduler") else None
    fifo_refused, lock_refused = _fifo(priority), _lock_memory()
    refused = "; ".join(r for r in (fifo_refused, lock_refused) if r) or None
    try:
        yield Realtime(0 if fifo_refused else priority, lock_refused is None, refused)
    finally:
        if lock_refused is None:
            _unlock_memory()
        if fifo_refused is None and own is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, *own)
