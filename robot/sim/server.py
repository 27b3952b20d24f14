"""A simulated Dynamixel chain behind a pseudo-terminal (or an in-process serial port), with wire timing,
fault injection and recording.

`SimulatedBus.receive(data, now_s)` is the core: bytes from the controller in, status packets out, each
with the time its last byte would leave a real servo — the instruction's own wire time (starting when
the wire is free: one packet at a time), then per reply the servo's Return Delay Time and the reply's
wire time at the servo's baud rate (10 bits per byte).
`PtyServer` runs that on a pty in a thread (the SDK opens the slave path like /dev/ttyUSB0);
`LoopbackSerial` is the same for platforms without ptys.
"""

from __future__ import annotations

import contextlib
import os
import random
import select
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

from ..dynamixel import protocol as p
from ..dynamixel.control_table import BAUD_BY_INDEX, FACTORY_BAUD, INDEX_BY_BAUD, RETURN_DELAY_UNIT_S, TABLES
from ..dynamixel.heartbeat import STALL_S, HeartbeatWriter
from ..dynamixel.models import MODELS
from ..realtime import realtime_thread
from ..rig import Rig
from .bus import SimServos
from .faults import FaultPlan
from .record import Recorder
from .servo import STEP_S, SimServo
from .twin import PhysicalTwin
from .variant import draw_variant

IDLE_POLL_S = 0.004  # with nothing on the wire, the servos are stepped (1 ms steps) this often
_TERMIOS_BAUDS = {getattr(termios, f"B{b}"): b for b in BAUD_BY_INDEX.values() if hasattr(termios, f"B{b}")}
READS = frozenset({p.READ, p.SYNC_READ, p.FAST_SYNC_READ, p.BULK_READ, p.FAST_BULK_READ})  # what reads the tables


@dataclass
class SimulatedBus:
    """Servos on one bus, as the controller sees them through the wire."""

    bus: SimServos = field(default_factory=SimServos)
    wire_time: bool = True
    faults: FaultPlan = field(default_factory=FaultPlan)
    recorder: Recorder | None = None
    twin: PhysicalTwin | None = None  # the physical twin steps the servos' shafts (robot/sim/twin.py)

    def __post_init__(self) -> None:
        self.parser = p.PacketParser()
        self._random = random.Random(self.faults.seed)
        self.time_s = 0.0
        self.client_baud: int | None = None  # the controller's baud rate, when the transport knows it
        self.lock = threading.RLock()
        self._wire_free_s = 0.0  # the bus is one wire: nothing starts before what is on it has ended
        self._held: list[bytes] = []  # late replies (fault `late`): they go out with the next instruction

    @classmethod
    def from_servos(cls, specs: list[tuple[int, str, float]], baud: int = 1_000_000, **kwargs) -> SimulatedBus:
        """Servos from (ID, model name, initial position in ticks)."""
        sim = cls(**kwargs)
        for servo_id, model, position in specs:
            sim.bus.add(SimServo(TABLES[model], MODELS[model], servo_id, position, INDEX_BY_BAUD[baud]))
        return sim

    # ---- time -------------------------------------------------------------------------------------
    def advance(self, now_s: float, sync: bool = True) -> None:
        """Run every servo in 1 ms steps up to now_s, applying due faults and recording positions; then
        (`sync`) bring their control tables up to date (a read instruction's handling does it anyway: only
        reads look at the present-state registers)."""
        with self.lock:
            while self.time_s + STEP_S <= now_s + 1e-12:
                self.time_s += STEP_S
                self.faults.apply_due(self.bus, self.time_s)
                for servo in self.bus.servos.values():
                    servo.advance(self.time_s, sync=False)
                if self.twin is not None:
                    self.twin.step()
                if self.recorder is not None:
                    self.recorder.sample(self.time_s, self.bus)
            if sync:
                for servo in self.bus.servos.values():
                    servo.advance(self.time_s)

    def excuse_silence(self, until_s: float) -> None:
        """The simulator did not watch the wire from its present time to `until_s`, and bytes came in
        that gap: the Bus Watchdog does not count it as silence (the servos still move through it)."""
        with self.lock:
            gap = max(0.0, until_s - self.time_s)
            for servo in self.bus.servos.values():
                servo.last_packet_s += gap

    # ---- bytes in, replies out --------------------------------------------------------------------
    def receive(self, data: bytes, now_s: float) -> list[tuple[float, bytes]]:
        """Handle bytes from the controller; returns (ready time s, bytes) of every reply, in order."""
        with self.lock:
            out: list[tuple[float, bytes]] = []
            for packet in self.parser.feed(data, now_s):
                start = max(now_s, self._wire_free_s) if self.wire_time else now_s
                arrived = start + (p.wire_time_s(len(packet.raw), self._baud_of(None)) if self.wire_time else 0.0)
                self.advance(arrived, sync=packet.instruction in READS)  # only a read looks at the tables
                if self.recorder is not None:
                    self.recorder.instruction(arrived, packet)
                self.bus.deaf = self._deaf()
                replies = self.bus.handle(packet, arrived)
                if self.recorder is not None:
                    self.recorder.refresh(self.bus)
                ready = arrived
                out.extend((arrived, late) for late in self._held)
                self._held = []
                for reply in replies:
                    data_out = self.faults.disturb(reply.data, self._random)
                    if data_out is None:
                        continue
                    if self.faults.is_late(self._random):
                        self._held.append(data_out)
                        continue
                    if self.wire_time and reply.servo is not None:
                        ready += reply.servo.get("return_delay_time") * RETURN_DELAY_UNIT_S
                        ready += p.wire_time_s(len(data_out), self._baud_of(reply.servo))
                    out.append((ready, data_out))
                self._wire_free_s = ready
            return out

    def _deaf(self) -> set[int]:
        """The servos that do not hear the controller: silenced by a fault, or at another baud rate."""
        return {
            sid for sid, s in self.bus.servos.items()
            if self.faults.is_silent(sid, self.time_s)
            or (self.client_baud is not None and BAUD_BY_INDEX.get(s.get("baud_rate")) != self.client_baud)
        }

    def _baud_of(self, servo: SimServo | None) -> int:
        if servo is not None:
            return BAUD_BY_INDEX.get(servo.get("baud_rate"), FACTORY_BAUD)
        first = next(iter(self.bus.servos.values()), None)
        return self.client_baud or (BAUD_BY_INDEX[first.get("baud_rate")] if first else FACTORY_BAUD)




def simulated_bus(rig: Rig, physics: bool = False, variant: int | None = None, **kwargs) -> SimulatedBus:
    """A SimulatedBus with one servo per rig joint, at the rig's baud rate, each at its rest pose; with
    `physics`, the servos drive the rig's physical twin (robot/sim/twin.py) instead of ideal shafts — with
    `variant`, a twin whose constants are drawn from that seed (robot/sim/variant.py)."""
    specs = [(j.servo_id, j.model.name, float(tick)) for j, tick in zip(rig.joints, rig.rest_ticks(), strict=True)]
    sim = SimulatedBus.from_servos(specs, baud=rig.baud, **kwargs)
    if physics:
        sim.twin = PhysicalTwin(rig, sim.bus.servos, draw_variant(rig, variant) if variant is not None else None)
    return sim


def _sleep_until(deadline: float, clock: Callable[[], float]) -> None:
    while True:
        remaining = deadline - clock()
        if remaining <= 0:
            return
        time.sleep(remaining - 0.0005 if remaining > 0.002 else 0)


class PtyServer:
    """Serve a SimulatedBus on a pseudo-terminal in a background thread."""

    def __init__(self, sim: SimulatedBus, clock: Callable[[], float] = time.monotonic) -> None:
        self.sim, self.clock = sim, clock
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self._stop = threading.Event()
        self._start = clock()
        self.started_at = self._start  # the clock reading at simulated time 0
        self.stalls: list[float] = []  # seconds the simulator did not run (see _serve)
        self.realtime = "none"  # the serving thread's scheduling (robot/realtime.py)
        self._heartbeat: HeartbeatWriter | None = None  # so the port excuses our stalls (on the monotonic clock)
        self._thread = threading.Thread(target=self._run, name="dynamixel-sim", daemon=True)
        self._closing = threading.Lock()  # who closes the descriptors: stop(), or a serving thread that outlived it
        self._ended = self._orphaned = False

    def start(self) -> PtyServer:
        if self.clock is time.monotonic:
            self._heartbeat = HeartbeatWriter(self.path, self.clock())
        self._thread.start()
        return self

    def now(self) -> float:
        return self.clock() - self._start

    def _client_baud(self) -> int | None:
        try:
            return _TERMIOS_BAUDS.get(termios.tcgetattr(self.slave)[5])
        except termios.error:
            return None

    def _run(self) -> None:
        try:
            with realtime_thread(self.clock is time.monotonic) as realtime:  # the servos' hardware never waits
                self.realtime = realtime.describe()
                self._serve()
        finally:
            with self._closing:
                self._ended = True
                if self._orphaned:  # stop() gave up waiting: the descriptors are closed now, not under us
                    self._close()

    def _serve(self) -> None:
        awake = self.now()  # the last moment the pty was looked at (or the replies were due out)
        unplug = self.sim.faults.unplug
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], IDLE_POLL_S)
            now = self.now()
            if not ready and now - awake > STALL_S:  # this thread was away: bytes may have come meanwhile,
                ready, _, _ = select.select([self.master], [], [], 0)  # look again before calling it silence
            if self._heartbeat is not None:
                self._heartbeat.beat(self._start + now, now - awake)
            if unplug is not None and now >= unplug:  # fault `unplug`: the adapter is pulled out
                master, self.master = self.master, -1  # stop() must not close a reused descriptor
                with contextlib.suppress(OSError):
                    os.close(master)
                break
            if not ready:
                self.sim.advance(now, sync=False)  # nobody reads the tables until the next instruction
                awake = now
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                break
            if now - awake > STALL_S:
                # The bytes came at some time in a gap when this thread did not run (a busy machine, or
                # the interpreter lock held elsewhere): the controller was not silent, so the gap must not
                # trip a Bus Watchdog.
                self.stalls.append(now - awake)
                self.sim.excuse_silence(now)
            self.sim.client_baud = self._client_baud()
            awake = now
            replies = self.sim.receive(data, now)
            if replies and self._heartbeat is not None:  # busy answering until then, not starved
                self._heartbeat.beat(self._start + replies[-1][0], 0.0)
            for ready_s, reply in replies:
                _sleep_until(self._start + ready_s, self.clock)
                os.write(self.master, reply)
                awake = max(awake, ready_s)
            # `awake`: when the replies were due to be out. If this thread was starved while answering, the
            # time past that is a stall too (before, it was not seen: the next frames then tripped the
            # watchdog of a controller that had kept writing).

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._closing:
            if not self._ended and self._thread.is_alive():  # still serving (starved, or stuck in a write): it
                self._orphaned = True  # closes them as it ends — closed under it, their numbers would be reused
                return                 # by the next pty, and it would answer that pty's packets
            self._close()

    def _close(self) -> None:
        if self._heartbeat is not None:
            self._heartbeat.close()
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class LoopbackSerial:
    """A pyserial-like port wired to a SimulatedBus in this process (for platforms without ptys).

    Give it to the SDK with `attach(port_handler)`. Replies become readable at their wire-time instant.
    """

    def __init__(self, sim: SimulatedBus, baudrate: int = 1_000_000, clock: Callable[[], float] = time.monotonic):
        self.sim, self.baudrate, self.clock = sim, baudrate, clock
        self._start = clock()
        self._pending: list[tuple[float, bytes]] = []
        self.is_open = True
        self.timeout = 0

    def _now(self) -> float:
        return self.clock() - self._start

    def write(self, data: bytes) -> int:
        self.sim.client_baud = self.baudrate
        self._pending.extend(self.sim.receive(bytes(data), self._now()))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        now = self._now()
        self.sim.advance(now, sync=False)  # the replies are made (and the tables synced) as packets come
        out = bytearray()
        while self._pending and self._pending[0][0] <= now and len(out) < size:
            ready, chunk = self._pending[0]
            take = chunk[: size - len(out)]
            out += take
            rest = chunk[len(take) :]
            if rest:
                self._pending[0] = (ready, rest)
            else:
                self._pending.pop(0)
        return bytes(out)

    @property
    def in_waiting(self) -> int:
        now = self._now()
        return sum(len(c) for t, c in self._pending if t <= now)

    def reset_input_buffer(self) -> None:
        now = self._now()
        self._pending = [(t, c) for t, c in self._pending if t > now]

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.is_open = False

    def attach(self, port_handler) -> None:
        """Make a dynamixel-sdk PortHandler use this port (instead of opening a device)."""
        port_handler.ser = self
        port_handler.is_open = True
        port_handler.baudrate = self.baudrate
        port_handler.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
