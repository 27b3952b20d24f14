"""The dry run beside busy processes: is `--sim` dependable on a loaded 2-core machine?

For each load N (busy-loop processes started beside the runs), RUNS runs each of
  perform --sim SONG (dense), perform --sim SONG --stream profiled,
  live --sim --from-file SONG --delay 1000 --duration S, check --sim
counting exit codes and whether each run wrote its report, plus the driver's bus cycle rate (goal sync
write + position sync read, 8 servos, 1 Mbps) against the wire limit, for the driver's BlockingPort and
the SDK's spinning PortHandler, in the same run. Prints JSON (medians).

Run: `.venv/bin/python bench/stress.py` (about 40 minutes; `--runs 2 --loads 0,4` for a quick look,
`--runs 0` for the bus cycle rates alone)
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dynamixel_sdk import PortHandler  # noqa: E402
from midi_dancer.robot.bus.driver import DynamixelBus  # noqa: E402
from midi_dancer.robot.dynamixel.control_table import PRESENT_POSITION  # noqa: E402
from midi_dancer.robot.realtime import realtime_thread  # noqa: E402
from midi_dancer.robot.rig import frame_wire_s, load_rig  # noqa: E402
from midi_dancer.robot.sim import SimProcess  # noqa: E402

SONG = ROOT.parent / "shared" / "midi" / "mozart__k545.mid"
CYCLE_S = 3.0
BUSY = "while True: pass"


def commands(song: Path, seconds: float) -> dict[str, list[str]]:
    base = [sys.executable, "-m", "midi_dancer.robot.cli"]
    return {
        "perform_dense": [*base, "perform", str(song), "--sim", "--quiet", "--no-music"],
        "perform_profiled": [*base, "perform", str(song), "--sim", "--quiet", "--no-music", "--stream", "profiled"],
        "live": [*base, "live", "--sim", "--from-file", str(song), "--delay", "1000", "--duration", str(seconds),
                 "--quiet"],
        "check": [*base, "check", "--sim"],
    }


def run_once(argv: list[str], folder: Path, k: int) -> dict:
    report = folder / f"r{k}.json"
    extra = [] if argv[3] == "check" else ["--report", str(report)]
    if argv[3] == "check":
        extra = ["--json"]
    started = time.monotonic()
    proc = subprocess.run([*argv, *extra], capture_output=True, text=True, cwd=ROOT, timeout=600)
    out: dict = {"exit": proc.returncode, "s": round(time.monotonic() - started, 1)}
    if argv[3] == "check":
        out["report"] = proc.returncode in (0, 4) and '"verdict"' in proc.stdout
    else:
        out["report"] = report.is_file()
        if report.is_file():
            data = json.loads(report.read_text())
            out["ended"] = data.get("ended")
            out["comm_errors"] = data.get("comm_errors")
            stalls = data.get("simulated", {}).get("stalls") or data.get("sim_stalls") or {}
            out["stalls"], out["stall_max_ms"] = stalls.get("count"), stalls.get("max_ms")
    if proc.returncode != 0:
        out["error"] = (proc.stderr.strip().splitlines() or [""])[-1][:200]
    return out


def cycle_rate(port_kind: str) -> float:
    """Goal write + position read cycles per second through the driver on a simulated rig."""
    rig = load_rig("upper-body-8")
    with SimProcess(rig) as sim:
        port = PortHandler(sim.path) if port_kind == "sdk" else None
        if port is not None:
            port.openPort()
            port.setBaudRate(rig.baud)
        bus = DynamixelBus.open(rig, port_name=sim.path, port=port)
        try:
            bus.verify()
            bus.configure(profiled=False)
            goal = bus.present_ticks()
            # The driver's loop at real-time priority as a show's (MIDI_DANCER_REALTIME=0: without); the SDK's
            # port spins while it waits for a reply, which at SCHED_FIFO starves the simulator's other threads
            # (and so the GIL its serving thread needs): measured at ordinary priority, as its users run it.
            with realtime_thread(port_kind == "driver"):
                cycles, end = 0, time.perf_counter() + CYCLE_S
                start = time.perf_counter()
                while time.perf_counter() < end:
                    bus.write_goals(goal)
                    bus.read_items(PRESENT_POSITION, 4, signed=True)
                    cycles += 1
                return cycles / (time.perf_counter() - start)
        finally:
            bus.close()


def under_load(n: int, runs: int, song: Path, seconds: float) -> dict:
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(n)]
    try:
        limit = 1.0 / frame_wire_s(8, 1_000_000)
        rates = {kind: cycle_rate(kind) for kind in ("driver", "sdk")}
        out: dict = {"busy_processes": n,
                     "cycle_hz": {k: round(v, 1) for k, v in rates.items()},
                     "cycle_ratio_to_wire_limit": {k: round(v / limit, 3) for k, v in rates.items()}}
        with tempfile.TemporaryDirectory() as folder:
            for name, argv in (commands(song, seconds).items() if runs else ()):  # --runs 0: the bus only
                results = [run_once(argv, Path(folder), k) for k in range(runs)]
                out[name] = {
                    "exit_0": sum(r["exit"] == 0 for r in results), "runs": runs,
                    "reports": sum(bool(r["report"]) for r in results),
                    "comm_errors_median": statistics.median([r.get("comm_errors") or 0 for r in results]),
                    "stall_max_ms": max((r.get("stall_max_ms") or 0 for r in results), default=0),
                    "failures": [r.get("error") for r in results if r["exit"] != 0],
                }
                print(f"load {n}: {name}: {out[name]['exit_0']}/{runs} exit 0", file=sys.stderr, flush=True)
        return out
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loads", default="0,2,4", help="busy processes beside the runs (comma-separated)")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--song", type=Path, default=SONG)
    parser.add_argument("--seconds", type=float, default=22.0, help="live --duration")
    args = parser.parse_args()
    song = args.song if args.song.is_file() else None
    if song is None:
        song = Path(tempfile.mkdtemp()) / "demo.mid"
        subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "demo-song", "-o", str(song)], check=True,
                       cwd=ROOT)
    results = [under_load(int(n), args.runs, song, args.seconds) for n in args.loads.split(",")]
    print(json.dumps({"benchmark": "dry run beside busy processes", "date": date.today().isoformat(),
                      "machine": f"{platform.machine()} Python {platform.python_version()}",
                      "song": song.name, "results": results}, indent=2))


if __name__ == "__main__":
    main()
