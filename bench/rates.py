"""How fast the perform loop can stream, on a quiet machine and beside busy processes.

The shortest real song (or the demo) performed on the simulated bus (upper-body-8, 8 servos at 1 Mbps,
dense streaming, the simulator in its own process) at 50, 100, 200, 400 and 800 Hz, first with nothing
else running, then beside `--busy N` processes spinning on the CPU (default 2; this machine has 2 cores).
Per rate: frames, overruns (deadlines missed by more than 10 ms), and the lateness of every deadline
(p99) against the period. A rate *holds* when its p99 lateness is below one period (the issue's
measure); overruns are listed beside it.
Prints JSON. Run: `.venv/bin/python bench/rates.py [--busy 2]` (about 4 minutes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import platform
import sys
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.robot.perform import PerformOptions  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.safety import SafetyOptions  # noqa: E402
from perform import run, songs  # noqa: E402

RATES = (50, 100, 200, 400, 800)


def _spin() -> None:
    while True:
        pass


def measure(song, base, busy: int) -> dict:
    spinners = [multiprocessing.get_context("spawn").Process(target=_spin, daemon=True) for _ in range(busy)]
    for p in spinners:
        p.start()
    try:
        out = {}
        for hz in RATES:
            rig = dataclasses.replace(base, control_hz=float(hz))
            result = run(song, rig, PerformOptions(safety=SafetyOptions(telemetry_hz=5.0)))
            period_ms = 1000.0 / hz
            out[hz] = {"overruns": result["overruns"], "jitter_p99_ms": result["jitter_p99_ms"],
                       "holds": result["jitter_p99_ms"] < period_ms}
            print(json.dumps({"busy": busy, "rate_hz": hz, **out[hz]}), file=sys.stderr)
        return out
    finally:
        for p in spinners:
            p.kill()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--busy", type=int, default=2, help="busy processes beside the second round")
    args = parser.parse_args()
    base = load_rig("upper-body-8")
    name, song = songs(1)[0]
    rounds = {0: measure(song, base, 0), args.busy: measure(song, base, args.busy)}
    print(json.dumps({
        "benchmark": "perform loop rates, quiet and beside busy processes", "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}, {multiprocessing.cpu_count()} cores",
        "song": name, "rounds": {f"busy {b}": r for b, r in rounds.items()},
        "highest_holding_hz": {f"busy {b}": max((hz for hz, r in rnd.items() if r["holds"]), default=None)
                               for b, rnd in rounds.items()},
    }, indent=2))


if __name__ == "__main__":
    main()
