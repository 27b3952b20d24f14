"""The issue's whole table, in lock-step: beat arrival on twin variants the controller does not know × real
songs (a fast one included) × dense and profiled streaming, with the rig file as shipped and after
`calibrate --latency` on each variant.

Each twin (the rig file's own and each seed's) is calibrated once, as a user calibrates a robot (`calibrate
--latency --sim --physics --variant SEED` on a copy of upper-body-8: real time, through the CLI). Every show
is then the real perform path in lock-step with its simulator (devtools/lockstep.py: the SDK, the driver,
the safety guard and the loop's deadlines on simulated time), so the figures do not depend on the
machine's load and a 130-s song takes a minute of CPU, not its length on the clock. Figures as `perform
--sim --report` gives them (robot/perform/analysis.py): beat arrival within 3 mm of each beat's planned
pose — reached, median and p95 of |true − planned| — and the worst joint's fidelity RMS.

Run: `.venv/bin/python bench/variant_table.py --seeds 0-9` (about 35 minutes on one core; `--jobs 2` splits
the twins over two processes); `--seconds 60` cuts each song (the rag is 130 s). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from variants import SONGS, calibrated_rig, planned_show, seeds  # noqa: E402

STREAMS = ("dense", "profiled")
RIGS = ("as shipped", "calibrated")
GOAL_P95_MS, GOAL_REACHED = 15.0, 0.95


def twin_rows(seed: int | None, songs: list[Path], seconds: float) -> list[dict]:
    """Every show of one twin: the shipped rig file and the one calibrated on it, each song, each stream."""
    from midi_dancer.robot.perform.performer import PerformOptions
    from midi_dancer.robot.rig import load_rig

    from devtools.lockstep import lockstep_show

    with tempfile.TemporaryDirectory() as folder:
        path, calibration = calibrated_rig(Path(folder), seed)
        rigs = {"as shipped": load_rig("upper-body-8"), "calibrated": load_rig(str(path))}
    rows = []
    for song in songs:
        for name, rig in rigs.items():
            plan, trajectory = planned_show(rig, song, seconds)
            for stream in STREAMS:
                report, figures = lockstep_show(rig, trajectory, np.asarray(plan.key_times_s),
                                                np.asarray(plan.beat_times), PerformOptions(streaming=stream),
                                                physics=True, variant=seed)
                arrival = figures.get("arrival", {})
                row = {"variant": seed, "song": song.name, "rig": name, "stream": stream, "ended": report.ended,
                       "compensation": report.compensation, "writes_per_s": round(
                           (report.commands or report.frames) / max(report.duration_s, 1e-9), 1),
                       **{k: arrival.get(k) for k in ("beats", "arrived", "error_median_ms", "error_p95_ms")},
                       "fidelity_worst_deg": round(max(figures.get("fidelity_rms_deg", {0: 0.0}).values()), 3),
                       **({"calibration": calibration} if name == "calibrated" else {})}
                print(json.dumps(row), file=sys.stderr, flush=True)
                rows.append(row)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Per song, rig and stream: the variants' medians and worst, and on how many the goal holds."""
    out = []
    for song in dict.fromkeys(r["song"] for r in rows):
        for rig in RIGS:
            for stream in STREAMS:
                same = [r for r in rows if (r["song"], r["rig"], r["stream"]) == (song, rig, stream)
                        and r["variant"] is not None and r["arrived"] is not None]
                if not same:
                    continue
                met = [r for r in same if r["error_p95_ms"] <= GOAL_P95_MS and r["arrived"] >= GOAL_REACHED]
                out.append({"song": song, "rig": rig, "stream": stream, "variants": len(same),
                            "goal_met_on": len(met),
                            "median_arrived": statistics.median(r["arrived"] for r in same),
                            "median_error_p95_ms": statistics.median(r["error_p95_ms"] for r in same),
                            "worst_error_p95_ms": max(r["error_p95_ms"] for r in same),
                            "worst_arrived": min(r["arrived"] for r in same),
                            "median_writes_per_s": statistics.median(r["writes_per_s"] for r in same)})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0-9", help="the variants (besides the rig file's own twin)")
    parser.add_argument("--songs", default="1,2,3", help="which of bench/variants.py's songs (1-based)")
    parser.add_argument("--seconds", type=float, default=60.0, help="each song cut to this long")
    parser.add_argument("--jobs", type=int, default=1, help="twins performed in this many processes")
    args = parser.parse_args()
    songs = [SONGS[int(k) - 1] for k in args.songs.split(",")]
    twins = seeds(args.seeds)
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = [r for batch in pool.map(twin_rows, twins, [songs] * len(twins), [args.seconds] * len(twins))
                    for r in batch]
    else:
        rows = [r for seed in twins for r in twin_rows(seed, songs, args.seconds)]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    print(json.dumps({"date": date.today().isoformat(), "machine": platform.machine(), "commit": commit.stdout.strip(),
                      "seconds": args.seconds, "summary": summary(rows), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
