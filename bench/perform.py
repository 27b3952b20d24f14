"""What the audience sees, on the simulated bus: beat alignment and timing, fidelity, bus load, jitter.

For five real songs (the shortest present, or the demo song), dense and profiled streaming, with and
without latency compensation (rig latency 15 ms, the order a real U2D2 + XL430 measures): the Beat
Alignment Score over music beats (Bailando) and over motion beats (AI Choreographer / FACT), σ = 50 ms,
the timing error of the nearest kinematic beat (median, p95), fidelity RMS (true vs planned joint
angles) and bus load. Then the loop's jitter at 100 Hz and the highest control rate it sustains on
8 servos at 1 Mbps vs. the wire-time limit of a sync write (dynamixel-notes.md: 1852 Hz).
Prints JSON. Run: `.venv/bin/python bench/perform.py [--quick]` (several minutes: songs play in real time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import sys
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.music import load_song, song_from_midi  # noqa: E402
from midi_dancer.planner.music.demo import demo_midi  # noqa: E402
from midi_dancer.planner.style import preset  # noqa: E402
from midi_dancer.robot.bus.driver import DynamixelBus  # noqa: E402
from midi_dancer.robot.perform import PerformOptions, perform  # noqa: E402
from midi_dancer.robot.perform.analysis import analyse_recording  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.safety import SafetyOptions  # noqa: E402
from midi_dancer.robot.show.parts import prepare_part  # noqa: E402
from midi_dancer.robot.show.request import ShowRequest  # noqa: E402
from midi_dancer.robot.sim import SimProcess  # noqa: E402
from songs import available_songs  # noqa: E402

LATENCY_MS = 15.0


def songs(count: int) -> list[tuple[str, object]]:
    """The `count` shortest real songs (each file loaded once), or the demo song."""
    loaded = sorted(((p.name, load_song(p)) for p in available_songs()), key=lambda item: item[1].duration_s)
    return loaded[:count] or [("demo", song_from_midi(demo_midi(), "demo"))]


def run(song, rig, options: PerformOptions, physics: bool = False) -> dict:
    part = prepare_part(song, rig, preset("default"), ShowRequest(sim=True), shared=False)  # the plan perform makes
    plan, trajectory = part.plan, part.trajectory
    keys = plan.key_times_s
    with SimProcess(rig, record=True, physics=physics) as server:  # as `perform --sim` runs it
        bus = DynamixelBus.open(rig, port_name=server.path)
        try:
            report = perform(bus, trajectory, keys, options)
        finally:
            bus.close()
    sim = analyse_recording(rig, trajectory, plan.beat_times, server.recording, report, server.started_at)
    fidelity = list(sim["fidelity_rms_deg"].values())
    arrival = {f"arrival_{k}": v for k, v in sim.get("arrival", {}).items()}
    return {**sim.get("beats", {}), **arrival, "fidelity_rms_deg_mean": round(float(np.mean(fidelity)), 3),
            "fidelity_rms_deg_worst": round(float(np.max(fidelity)), 3),
            "bus_load": sim["bus_load"], "overruns": report.overruns, "jitter_p99_ms": round(report.jitter_p99_ms, 3)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="one song, fewer rates")
    args = parser.parse_args()
    base = load_rig("upper-body-8")
    rows = []
    chosen = songs(1 if args.quick else 5)
    for name, song in chosen:
        for streaming in ("dense", "profiled"):
            for compensate in (False, True):
                rig = dataclasses.replace(base, latency_ms=LATENCY_MS)
                result = run(song, rig, PerformOptions(streaming=streaming, latency_compensation=compensate))
                rows.append({"song": name, "streaming": streaming, "latency_compensation": compensate, **result})
                print(json.dumps(rows[-1]), file=sys.stderr)
    summary = {}
    for streaming in ("dense", "profiled"):
        for compensate in (False, True):
            sel = [r for r in rows if r["streaming"] == streaming and r["latency_compensation"] == compensate]
            summary[f"{streaming}{'+latency' if compensate else ''}"] = {
                k: round(statistics.median(r[k] for r in sel), 4)
                for k in ("bas_music", "bas_motion", "error_median_ms", "error_p95_ms", "fidelity_rms_deg_mean",
                          "bus_load")}
    short = chosen[0][1]
    rates = {}
    for hz in ((100, 400) if args.quick else (100, 200, 400, 800)):
        rig = dataclasses.replace(base, control_hz=float(hz))
        result = run(short, rig, PerformOptions(safety=SafetyOptions(telemetry_hz=5.0)))
        rates[hz] = {"overruns": result["overruns"], "jitter_p99_ms": result["jitter_p99_ms"]}
        print(json.dumps({"rate_hz": hz, **rates[hz]}), file=sys.stderr)
    sustained = max((hz for hz, r in rates.items() if r["overruns"] == 0), default=None)
    print(json.dumps({
        "benchmark": "performing on the simulated bus", "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}",
        "latency_ms_when_compensated": LATENCY_MS, "summary_median": summary,
        "jitter_p99_ms_at_100hz": rates[100]["jitter_p99_ms"], "rates": rates,
        "highest_rate_without_overruns_hz": sustained, "sync_write_wire_limit_hz": round(1e6 / (10 * (14 + 5 * 8)), 1),
        "rows": rows,
    }, indent=2))


if __name__ == "__main__":
    main()
