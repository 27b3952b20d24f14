"""Segmentation speed and quality: the paper's interval DP against the exact optimiser.

Melodies are real songs' melodies laid end to end (../shared/midi and openttd-openmsx; the bundled
demo song when none is present), cut to n entries. For each n: median wall time of each method on one
core, mean segment score, segments, and peak memory (tracemalloc, a separate run). Two settings:
the default limits (SegmentLimits(): ≤ 8 beats, ≤ 32 entries per segment) and no limits (the paper
as written). Prints JSON; docs/benchmarks.md has the latest table.

Run: `.venv/bin/python bench/segment.py [--quick]`
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from datetime import date  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.music import Melody  # noqa: E402
from midi_dancer.planner.segment import SegmentLimits, segment_melody  # noqa: E402
from songs import available_songs, long_melody  # noqa: E402

PAPER_SIZES = (250, 500, 1000, 2000)
OPTIMAL_SIZES = (250, 500, 1000, 2000, 5000, 10000, 20000)
UNLIMITED_OPTIMAL_MAX = 2000  # no limits: the cost matrix is n², fine up to here


def timed(melody: Melody, method: str, limits: SegmentLimits, repeats: int) -> dict:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = segment_melody(melody, method=method, limits=limits)
        times.append(time.perf_counter() - start)
    tracemalloc.start()
    segment_melody(melody, method=method, limits=limits)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {
        "seconds": round(statistics.median(times), 5),
        "mean_score": round(result.mean_score, 9),
        "segments": len(result),
        "passes": result.passes,
        "peak_mb": round(peak / 2**20, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only (a smoke run)")
    args = parser.parse_args()
    paper_sizes = PAPER_SIZES[:2] if args.quick else PAPER_SIZES
    optimal_sizes = OPTIMAL_SIZES[:3] if args.quick else OPTIMAL_SIZES
    settings = {"default limits": SegmentLimits(), "no limits": SegmentLimits.none()}
    rows = []
    for label, limits in settings.items():
        for n in optimal_sizes:
            if limits.max_notes is None and n > UNLIMITED_OPTIMAL_MAX:
                continue
            melody = long_melody(entries=n)
            row = {"limits": label, "n": n, "optimal": timed(melody, "optimal", limits, repeats=5)}
            if n in paper_sizes:
                row["paper"] = timed(melody, "paper", limits, repeats=3 if n <= 500 else 1)
                row["speedup"] = round(row["paper"]["seconds"] / row["optimal"]["seconds"], 1)
                row["optimal_not_worse"] = row["optimal"]["mean_score"] <= row["paper"]["mean_score"] + 1e-12
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    default_rows = {r["n"]: r for r in rows if r["limits"] == "default limits"}
    at_1000 = default_rows.get(1000, {})
    checks = {
        "speedup_at_1000": at_1000.get("speedup"),
        "speedup_at_1000_ok": (at_1000.get("speedup") or 0) >= 100,
        "optimal_never_worse": all(r.get("optimal_not_worse", True) for r in rows),
        "seconds_at_10000": default_rows.get(10000, {}).get("optimal", {}).get("seconds"),
    }
    if 1000 in default_rows and 10000 in default_rows:
        ratio = default_rows[10000]["optimal"]["seconds"] / default_rows[1000]["optimal"]["seconds"]
        checks["time_ratio_10000_over_1000"] = round(ratio, 2)  # 10 = linear
    print(json.dumps({
        "benchmark": "segmentation",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()} numpy {np.__version__}",
        "songs": len(available_songs()),
        "checks": checks,
        "rows": rows,
    }, indent=2))


if __name__ == "__main__":
    main()
