"""Control-cycle rate through the real dynamixel-sdk against the simulated bus, vs. the wire-time limit.

Per cycle: sync write of Goal Position (4 bytes) to 8 servos, then sync read of Present Position (4
bytes) from them, at 1 Mbps with Return Delay Time 0. The wire-time limit of that cycle is
1 / ((14 + 5N + 14 + N + 15N) bytes · 10 bits / baud) = 510 Hz for N = 8 (dynamixel-notes.md).
Also without wire timing (the simulator's own speed). Median of 5 runs of 2 s. Prints JSON.
Run: `.venv/bin/python bench/simbus.py`
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler  # noqa: E402
from midi_dancer.robot.sim import PtyServer, SimulatedBus  # noqa: E402

SERVOS = 8
BAUD = 1_000_000
RUN_S = 2.0
RUNS = 5
GOAL, PRESENT, TORQUE, RDT = 116, 132, 64, 9


def wire_limit_hz(n: int = SERVOS, baud: int = BAUD) -> float:
    return baud / (10 * ((14 + 5 * n) + (14 + n) + 15 * n))


def cycles_per_s(wire_time: bool) -> tuple[float, int]:
    sim = SimulatedBus.from_servos([(i, "XL430-W250", 2048.0) for i in range(1, SERVOS + 1)], baud=BAUD,
                                   wire_time=wire_time)
    with PtyServer(sim) as server:
        port, ph = PortHandler(server.path), PacketHandler(2.0)
        port.openPort()
        port.setBaudRate(BAUD)
        for i in range(1, SERVOS + 1):
            ph.write1ByteTxRx(port, i, RDT, 0)
            ph.write1ByteTxRx(port, i, TORQUE, 1)
        writer, reader = GroupSyncWrite(port, ph, GOAL, 4), GroupSyncRead(port, ph, PRESENT, 4)
        for i in range(1, SERVOS + 1):
            writer.addParam(i, list((2048).to_bytes(4, "little")))
            reader.addParam(i)
        cycles = failures = 0
        end = time.perf_counter() + RUN_S
        start = time.perf_counter()
        while time.perf_counter() < end:
            goal = 2048 + (cycles % 200)
            for i in range(1, SERVOS + 1):
                writer.changeParam(i, list(goal.to_bytes(4, "little")))
            writer.txPacket()
            failures += reader.txRxPacket() != COMM_SUCCESS
            cycles += 1
        elapsed = time.perf_counter() - start
        port.closePort()
    return cycles / elapsed, failures


def main() -> None:
    results = {}
    for label, wire in (("wire_time", True), ("no_wire_time", False)):
        runs = [cycles_per_s(wire) for _ in range(RUNS)]
        results[label] = {"median_hz": round(statistics.median(r[0] for r in runs), 1),
                          "runs_hz": [round(r[0], 1) for r in runs], "failures": sum(r[1] for r in runs)}
    limit = wire_limit_hz()
    print(json.dumps({
        "benchmark": "simulated bus control cycle (sync write + sync read, 8 servos, 1 Mbps, RDT 0)",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}",
        "wire_limit_hz": round(limit, 1),
        "achieved": results,
        "ratio_to_wire_limit": round(results["wire_time"]["median_hz"] / limit, 3),
    }, indent=2))


if __name__ == "__main__":
    main()
