"""Motion planning speed: plan a 10-minute song and sample every channel at 100 Hz.

Goal: planning + sampling take under 1 % of the song's duration (6 s for 10 minutes). Median of 5 runs
on one core, with the time of segmentation alone as the in-run baseline. Prints JSON.
Run: `.venv/bin/python bench/plan.py`
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from datetime import date  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.motion import plan_motion, segment_with_style  # noqa: E402
from midi_dancer.planner.motion.plan import dance_melody  # noqa: E402
from midi_dancer.planner.music.texture import melody_texture  # noqa: E402
from midi_dancer.planner.style import Style  # noqa: E402
from songs import available_songs, long_melody  # noqa: E402

SONG_SECONDS = 600.0
RATE_HZ = 100.0
RUNS = 5


def main() -> None:
    bpm = 120.0
    melody = long_melody(beats=SONG_SECONDS * bpm / 60.0, bpm=bpm)
    style = Style()
    t = np.arange(0.0, float(melody.onset_s[-1] + melody.sound_s[-1]), 1.0 / RATE_HZ)
    segment_s, plan_s, sample_s = [], [], []
    for _ in range(RUNS):
        start = time.perf_counter()
        texture = melody_texture(melody)
        danced = dance_melody(melody, texture, style)
        segmentation = segment_with_style(danced, style)
        segmented = time.perf_counter()
        plan = plan_motion(danced, style, segmentation, texture)
        planned = time.perf_counter()
        plan.sample(t)
        sampled = time.perf_counter()
        segment_s.append(segmented - start)
        plan_s.append(planned - segmented)
        sample_s.append(sampled - planned)
    total = statistics.median([a + b + c for a, b, c in zip(segment_s, plan_s, sample_s, strict=True)])
    duration = float(t[-1])
    print(json.dumps({
        "benchmark": "motion planning",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()} numpy {np.__version__}",
        "songs": len(available_songs()),
        "song_seconds": round(duration, 1),
        "entries": len(melody),
        "segments": len(plan.segmentation),
        "samples": len(t),
        "median_seconds": {"segment": round(statistics.median(segment_s), 4),
                           "plan": round(statistics.median(plan_s), 4),
                           "sample_100hz": round(statistics.median(sample_s), 4),
                           "total": round(total, 4)},
        "fraction_of_song": round(total / duration, 5),
        "goal_under_1_percent": total / duration < 0.01,
    }, indent=2))


if __name__ == "__main__":
    main()
