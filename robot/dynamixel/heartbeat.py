"""A simulated bus's heartbeat: how the port tells a simulator starved of CPU from a silent servo.

On a loaded machine the simulator's process can go unscheduled for a few hundred milliseconds. Its
servos do not answer meanwhile — not because they failed, but because the program playing them did not
run. A real servo has no such excuse, so the port's timeouts must stay exactly as strict on real
hardware; they are stretched only by time a simulator *says* it did not run.

The simulator serving a pty (`robot.sim.PtyServer`) keeps a small file per pty, mapped into memory:
its process ID, the monotonic clock (system-wide on Linux and macOS) at its last look at the wire, and
the total seconds it was starved so far (gaps of more than `STALL_S` between two looks). The port
(`BlockingPort`) finds the file by the pty's name when it opens a port; a device without one — every
real adapter — has no heartbeat, and nothing changes.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import struct
import tempfile
import time
from pathlib import Path

STALL_S = 0.010  # a gap this long between two looks at the wire: the simulator itself was not running
_FORMAT = "<8sqdd"  # magic, simulator pid, last look (monotonic s), starved total (s)
_MAGIC = b"mdsimhb1"
_SIZE = struct.calcsize(_FORMAT)


def heartbeat_path(port_name: str) -> Path:
    """Where the simulator serving `port_name` (a pty path such as /dev/pts/5) keeps its heartbeat."""
    folder = Path(tempfile.gettempdir()) / f"midi-dancer-sim-{os.getuid()}"
    return folder / os.path.realpath(port_name).strip("/").replace("/", "-")


class HeartbeatWriter:
    """The simulator's side: `beat(now, starved_s)` after every look at the wire (cheap: a memory write)."""

    def __init__(self, port_name: str, now: float) -> None:
        self.path = heartbeat_path(port_name)
        self.path.parent.mkdir(mode=0o700, exist_ok=True)
        temporary = self.path.with_suffix(".tmp")
        temporary.write_bytes(struct.pack(_FORMAT, _MAGIC, os.getpid(), now, 0.0))
        os.replace(temporary, self.path)  # a reader never sees a half-written file
        with open(self.path, "r+b") as file:
            self._map = mmap.mmap(file.fileno(), _SIZE)
        self.starved_s = 0.0

    def beat(self, now: float, gap_s: float) -> None:
        """The simulator looks at the wire at `now`, `gap_s` after its previous look."""
        if gap_s > STALL_S:
            self.starved_s += gap_s
            struct.pack_into("<d", self._map, 24, self.starved_s)  # the total first: a reader may count
        struct.pack_into("<d", self._map, 16, now)  # a gap twice, never miss one

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._map.close()
        with contextlib.suppress(OSError):
            self.path.unlink()


class HeartbeatReader:
    """The port's side: `starved_s(now)` is the simulator's starved seconds so far, the gap it is in now
    included (it grows while the simulator does not run)."""

    def __init__(self, data: mmap.mmap) -> None:
        self._map = data

    @classmethod
    def find(cls, port_name: str) -> HeartbeatReader | None:
        """The heartbeat of a live simulator serving `port_name`, or None (a real adapter)."""
        try:
            with open(heartbeat_path(port_name), "rb") as file:
                data = mmap.mmap(file.fileno(), _SIZE, access=mmap.ACCESS_READ)
        except (OSError, ValueError):
            return None
        magic, pid, _, _ = struct.unpack(_FORMAT, data)
        if magic != _MAGIC or not _alive(pid):
            data.close()
            return None
        return cls(data)

    def starved_s(self, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        _, _, last_look, starved = struct.unpack(_FORMAT, self._map)
        gap = now - last_look
        return starved + (gap if gap > STALL_S else 0.0)

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._map.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
