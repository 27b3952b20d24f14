"""Sampling a long plan: time and peak memory of `MotionPlan.sample` at 50 Hz, in one call and in chunks.

Real melodies laid end to end (bench/songs.py `long_melody`) to 1 and to 27 minutes; process time and the
peak of NumPy's allocations (tracemalloc) while sampling the whole plan in one call, then in 1-minute
chunks. Goal: a 27-minute song under 50 MB, time linear in the length.
Prints JSON. Run: `.venv/bin/python bench/sampling.py` (under a minute).
"""

from __future__ import annotations

import json
import platform
import sys
import time
import tracemalloc
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.motion import plan_motion  # noqa: E402
from songs import long_melody  # noqa: E402

RATE_HZ = 50.0
CHUNK_S = 60.0


def measure(minutes: float) -> dict:
    plan = plan_motion(long_melody(beats=minutes * 120))
    t = np.arange(0, plan.duration_s, 1 / RATE_HZ)
    tracemalloc.start()
    start = time.process_time()
    plan.sample(t)
    one_call = time.process_time() - start
    _, peak_one = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    start = time.process_time()
    step = int(CHUNK_S * RATE_HZ)
    for k in range(0, len(t), step):
        plan.sample(t[k : k + step])
    chunked = time.process_time() - start
    _, peak_chunked = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"minutes": minutes, "samples": len(t), "one_call_cpu_s": round(one_call, 3),
            "chunked_cpu_s": round(chunked, 3), "one_call_peak_mb": round(peak_one / 1e6, 1),
            "chunked_peak_mb": round(peak_chunked / 1e6, 1)}


def main() -> None:
    rows = [measure(m) for m in (1.0, 27.0)]
    print(json.dumps({"benchmark": "sampling a long plan", "date": date.today().isoformat(),
                      "machine": f"{platform.machine()} Python {platform.python_version()}", "rows": rows,
                      "cpu_per_minute_ratio": round((rows[1]["one_call_cpu_s"] / 27) / rows[0]["one_call_cpu_s"], 2)},
                     indent=2))


if __name__ == "__main__":
    main()
