"""What `perform` and `live` share: the bus (real, or the simulator started for --sim) and Ctrl-C."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

from robot.dynamixel.driver import DynamixelBus
from robot.rig import Rig
from robot.sim import PtyServer, Recorder, parse_faults, simulated_rig


@contextlib.contextmanager
def bus_session(rig: Rig, port: str | None, sim: bool, faults: str | None = None,
                recorder: Recorder | None = None) -> Iterator[tuple[DynamixelBus, PtyServer | None]]:
    """The open bus (on `port`, or on a simulated rig when `sim`), closed (and the simulator stopped) after."""
    server = PtyServer(simulated_rig(rig, faults=parse_faults(faults), recorder=recorder)).start() if sim else None
    try:
        bus = DynamixelBus.open(rig, port_name=server.path if server else port)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    try:
        yield bus, server
    finally:
        with contextlib.suppress(Exception):
            bus.close()
        if server is not None:
            server.stop()


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by Ctrl-C or SIGTERM (the loop then stops safely); the old handlers come back after."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
