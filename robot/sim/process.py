"""The simulated rig in a process of its own, served on a pseudo-terminal.

`perform --sim` and `live --sim` use it: a simulator thread inside the controller's process competes
with it for the interpreter lock — the live loop's replans took twice as long, and a starved simulator
answered late — while a real bus runs beside the controller, not inside it. The child serves a
`PtyServer` exactly as `midi-dancer sim` does; the controller opens the pty by its path. When it stops,
the child sends back its stalls and (when asked) its 1 kHz record as arrays (`Recorder.arrays`).

The child ignores Ctrl-C, SIGTERM, SIGHUP and SIGQUIT (a terminal, or `kill -- -PGID`, sends them to the
whole process group; they are blocked from before it starts): the controller must still ramp the
simulated robot to rest after one. It stops when told, or
when the controller is gone (its pipe closes).
"""

from __future__ import annotations

import contextlib
import multiprocessing
from multiprocessing.connection import Connection

import numpy as np
from midi_dancer.errors import EXIT_NOT_READY, MidiDancerError

from ..rig import Rig
from ..stop_signals import ignore_ending_signals, signals_held
from .faults import FaultPlan

START_TIMEOUT_S = 30.0  # a fresh interpreter importing numpy on a busy machine
STOP_TIMEOUT_S = 30.0  # a long song's record is large


class SimulatorError(MidiDancerError):
    """The simulator's process did not start or did not answer: the simulated bus is not ready (exit 4)."""

    exit_code = EXIT_NOT_READY


class SimProcess:
    """A simulated rig served by a child process; `path` is its pty (open it like /dev/ttyUSB0)."""

    def __init__(self, rig: Rig, faults: FaultPlan | None = None, record: bool = False,
                 physics: bool = False, variant: int | None = None) -> None:
        self.rig, self.faults, self.record, self.physics = rig, faults or FaultPlan(), record, physics
        self.variant = variant  # the twin's seed (robot/sim/variant.py), with `physics`
        self.path = ""
        self.started_at = 0.0  # the monotonic clock (system-wide) at simulated time 0
        self.stalls: list[float] = []  # seconds the simulator did not run (PtyServer.stalls)
        self.recording: dict[str, np.ndarray] | None = None  # after stop, when `record`
        self.realtime = "none"  # after stop: the serving thread's scheduling (PtyServer.realtime)

    def start(self) -> SimProcess:
        context = multiprocessing.get_context("spawn")  # never fork a process with MIDI threads running
        self._conn, child = context.Pipe()
        args = (self.rig, self.faults, self.record, self.physics, self.variant, child)
        self._process = context.Process(target=_serve, args=args, name="dynamixel-sim", daemon=True)
        with signals_held():  # the child starts with them blocked, and ignores them before they reach it
            self._process.start()
        child.close()
        if not self._conn.poll(START_TIMEOUT_S):
            self._process.kill()
            raise SimulatorError(f"the simulator's process did not start within {START_TIMEOUT_S:g} s")
        try:
            kind, *rest = self._conn.recv()
        except EOFError:
            raise SimulatorError("the simulator's process ended before it started serving") from None
        if kind != "ready":
            raise SimulatorError(f"the simulator could not start: {rest[0]}")
        self.path, self.started_at = rest
        return self

    def stop(self) -> None:
        """Stop the simulator; then `stalls`, `recording` and `realtime` hold what it saw."""
        if not hasattr(self, "_process") or not self._process.is_alive():
            return
        try:
            self._conn.send("stop")
            if self._conn.poll(STOP_TIMEOUT_S):
                _, self.stalls, self.recording, self.realtime = self._conn.recv()
        except (EOFError, OSError):
            pass  # it is gone already: nothing more to learn from it
        self._process.join(timeout=5.0)
        if self._process.is_alive():
            self._process.kill()
        self._conn.close()

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _serve(rig: Rig, faults: FaultPlan, record: bool, physics: bool, variant: int | None, conn: Connection) -> None:
    """The child: serve the rig on a pty until told to stop (or the controller is gone)."""
    ignore_ending_signals()  # `kill -- -PGID`, a closed terminal's SIGHUP too: the controller ramps to rest first
    from .record import Recorder
    from .server import PtyServer, simulated_bus

    try:
        recorder = Recorder() if record else None
        server = PtyServer(simulated_bus(rig, physics, variant, faults=faults, recorder=recorder)).start()
    except Exception as exc:  # noqa: BLE001 - reported to the controller in one line
        conn.send(("error", str(exc)))
        return
    conn.send(("ready", server.path, server.started_at))
    with contextlib.suppress(EOFError):
        conn.recv()
    server.stop()
    with contextlib.suppress(BrokenPipeError, OSError):
        conn.send(("done", server.stalls, recorder.arrays() if recorder is not None else None, server.realtime))
