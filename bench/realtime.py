"""Real-time scheduling against none, beside busy processes, in the same run (robot/realtime.py).

Three measures, each with the show's threads at SCHED_FIFO where the machine allows it and with
`MIDI_DANCER_REALTIME=0` (ordinary scheduling), alternated run by run so both see the same machine:

- `sleep`: a thread sleeping 3 ms, 2,000 times: how late it wakes (ms; p50, p99, max).
- `dry_run`: `perform --sim --quiet --no-music --report` of a real song (upper-body-8, 50 Hz): exit
  code, overruns, dropped frames, deadline jitter p99, the simulator's longest stall, the wrist's
  arrival on the plan's beats (median error), and what the report says it got (`realtime`).
- `link`: the two-robot Link rehearsal of tests/test_stage.py (arm-torso-4 and a second rig, a DAW at
  60 → 45 BPM, in a private network namespace): the second robot's offset from the first at each beat
  (p95 and max over a run's beats). Skipped where a private network cannot be made.

Prints JSON (medians over runs). Run: `.venv/bin/python bench/realtime.py [--busy 4] [--runs 5]`
(about 10 minutes at the defaults; `--only sleep,dry_run` to leave some out).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from midi_dancer.robot.realtime import OFF_VARIABLE, realtime_thread  # noqa: E402

from tests.link_show import in_private_network, private_network_unavailable  # noqa: E402

SONG = ROOT.parent / "shared" / "midi" / "mozart__k545.mid"  # 21.8 s
BUSY = "while True: pass"
MODES = {"realtime": "1", "ordinary": "0"}  # the value of MIDI_DANCER_REALTIME


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def sleep_lateness(mode: str, sleeps: int = 2000, period_s: float = 0.003) -> dict:
    """How late a thread wakes from a `period_s` sleep (ms), under the mode's scheduling."""
    late: list[float] = []

    def body() -> None:
        os.environ[OFF_VARIABLE] = MODES[mode]
        with realtime_thread():
            for _ in range(sleeps):
                start = time.monotonic()
                time.sleep(period_s)
                late.append(1000 * (time.monotonic() - start - period_s))

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    os.environ.pop(OFF_VARIABLE, None)
    return {"p50_ms": round(statistics.median(late), 3), "p99_ms": round(percentile(late, 0.99), 3),
            "max_ms": round(max(late), 3)}


def dry_run(mode: str, song: Path, folder: Path) -> dict:
    report = folder / f"{mode}.json"
    proc = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "perform", str(song), "--sim", "--quiet",
                           "--no-music", "--report", str(report)], capture_output=True, text=True, cwd=ROOT,
                          timeout=600, env={**os.environ, OFF_VARIABLE: MODES[mode]})
    out: dict = {"exit": proc.returncode}
    if report.is_file():
        data = json.loads(report.read_text())
        simulated = data.get("simulated", {})
        out.update(overruns=data["overruns"], dropped_frames=data["dropped_frames"],
                   jitter_p99_ms=data["jitter_p99_ms"], stall_max_ms=simulated.get("stalls", {}).get("max_ms"),
                   arrival_error_median_ms=simulated.get("arrival", {}).get("error_median_ms"),
                   realtime=data["realtime"], sim_realtime=simulated.get("realtime"))
    if proc.returncode:
        out["error"] = (proc.stderr.strip().splitlines() or [""])[-1][:200]
    return out


def second_rig(folder: Path) -> Path:
    from midi_dancer.robot.rig import CALIBRATION_DIR

    text = (CALIBRATION_DIR / "arm-torso-4.toml").read_text().replace('name = "arm-torso-4"', 'name = "robot-b"', 1)
    path = folder / "robot-b.toml"
    path.write_text(text)
    return path


def link_run(mode: str, folder: Path) -> dict:
    run = subprocess.run(in_private_network([sys.executable, "-m", "tests.link_show", str(folder / mode), "--rig",
                                             "arm-torso-4", "--rig", str(second_rig(folder)), "--tempo", "60",
                                             "--change-to", "45", "--change-after", "3", "--stop-after", "2"]),
                         capture_output=True, text=True, timeout=600, cwd=ROOT,
                         env={**os.environ, OFF_VARIABLE: MODES[mode]})
    if run.returncode:
        return {"exit": run.returncode, "error": run.stderr.strip()[-300:]}
    offset = json.loads(run.stdout.strip().splitlines()[-1])["robot2_offset_ms"]
    return {"exit": 0, "p95_abs_ms": offset["p95_abs"], "max_abs_ms": offset["max_abs"], "beats": offset["beats"]}


def summary(runs: list[dict], keys: tuple[str, ...]) -> dict:
    out: dict = {"runs": len(runs)}
    if any("exit" in r for r in runs):
        out["exit_0"] = sum(r["exit"] == 0 for r in runs)
    for key in keys:
        values = [r[key] for r in runs if r.get(key) is not None]
        if values:
            out[f"{key}_median"] = round(statistics.median(values), 3)
            out[f"{key}_worst"] = round(max(values), 3)
    errors = [r["error"] for r in runs if "error" in r]
    if errors:
        out["errors"] = errors
    said = {r.get("realtime") for r in runs} - {None}
    if said:
        out["realtime"] = sorted(said)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=4, help="busy-loop processes beside the runs")
    parser.add_argument("--runs", type=int, default=5, help="runs of each mode")
    parser.add_argument("--song", type=Path, default=SONG)
    parser.add_argument("--only", default="sleep,dry_run,link", help="which measures (comma-separated)")
    args = parser.parse_args()
    only = set(args.only.split(","))
    results: dict = {mode: {"sleep": [], "dry_run": [], "link": []} for mode in MODES}
    link_skipped = private_network_unavailable() if "link" in only else "not asked for"
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(args.busy)]
    try:
        with tempfile.TemporaryDirectory() as folder:
            for k in range(args.runs):
                for mode in MODES:
                    if "sleep" in only:
                        results[mode]["sleep"].append(sleep_lateness(mode))
                    if "dry_run" in only:
                        results[mode]["dry_run"].append(dry_run(mode, args.song, Path(folder)))
                    if not link_skipped:
                        results[mode]["link"].append(link_run(mode, Path(folder)))
                    print(f"run {k + 1}/{args.runs} {mode} done", file=sys.stderr, flush=True)
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    out: dict = {"benchmark": "real-time scheduling against none", "date": date.today().isoformat(),
                 "machine": f"{platform.machine()} Python {platform.python_version()}, {os.cpu_count()} cores",
                 "busy_processes": args.busy, "song": args.song.name}
    for mode in MODES:
        out[mode] = {
            "sleep": summary(results[mode]["sleep"], ("p50_ms", "p99_ms", "max_ms")),
            "dry_run": summary(results[mode]["dry_run"], ("overruns", "dropped_frames", "jitter_p99_ms",
                                                          "stall_max_ms", "arrival_error_median_ms")),
            "link": (summary(results[mode]["link"], ("p95_abs_ms", "max_abs_ms")) if not link_skipped
                     else f"skipped: {link_skipped}"),
        }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
