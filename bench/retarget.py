"""Retargeting every real song onto both default rigs: the feasibility report per song, and the time.

Prints JSON: per song and rig, samples limited, largest change (deg), worst speed ratio before/after,
unreachable wrist targets, feasibility iterations, seconds. Run: `.venv/bin/python bench/retarget.py`
"""

from __future__ import annotations

import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: devtools/

import numpy as np  # noqa: E402
from midi_dancer.planner.motion import plan_song  # noqa: E402
from midi_dancer.planner.music import load_song  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.rig.retarget import retarget  # noqa: E402
from songs import available_songs  # noqa: E402

from devtools.accents import accent_offsets  # noqa: E402

RIGS = ("upper-body-8", "arm-torso-4")


def main() -> None:
    rows = []
    for path in available_songs():
        plan = plan_song(load_song(path))
        for name in RIGS:
            start = time.perf_counter()
            rig = load_rig(name)
            trajectory, report = retarget(plan, rig)
            seconds = time.perf_counter() - start
            offsets = accent_offsets(plan, rig, trajectory) * rig.control_hz  # in control periods
            rows.append({
                "song": path.name, "rig": name, "song_s": round(plan.duration_s, 1), "seconds": round(seconds, 3),
                "limited_samples": report.limited_samples, "samples": report.samples,
                "largest_change_deg": round(report.largest_change_deg, 3),
                "demanded_speed_ratio": round(max(j.demanded_speed_ratio for j in report.joints), 3),
                "worst_speed_ratio": round(report.worst_speed_ratio, 4),
                "worst_acceleration_ratio": round(max(j.acceleration_ratio for j in report.joints), 4),
                "unreachable": sum(report.unreachable_samples.values()), "iterations": report.iterations,
                "accents": len(offsets), "accents_within_1_period": int(np.sum(np.abs(offsets) <= 1 + 1e-6)),
                "worst_accent_offset_periods": round(float(np.abs(offsets).max(initial=0.0)), 2),
            })
            print(json.dumps(rows[-1]), file=sys.stderr)
    summary = {
        rig: {
            "songs": sum(r["rig"] == rig for r in rows),
            "max_largest_change_deg": max((r["largest_change_deg"] for r in rows if r["rig"] == rig), default=None),
            "max_worst_speed_ratio": max((r["worst_speed_ratio"] for r in rows if r["rig"] == rig), default=None),
            "max_demanded_speed_ratio": max((r["demanded_speed_ratio"] for r in rows if r["rig"] == rig),
                                            default=None),
            "total_seconds": round(sum(r["seconds"] for r in rows if r["rig"] == rig), 2),
            "accents": sum(r["accents"] for r in rows if r["rig"] == rig),
            "accents_within_1_period": sum(r["accents_within_1_period"] for r in rows if r["rig"] == rig),
            "worst_accent_offset_periods": max((r["worst_accent_offset_periods"] for r in rows if r["rig"] == rig),
                                               default=None),
            "total_song_seconds": round(sum(r["song_s"] for r in rows if r["rig"] == rig), 1),
        }
        for rig in RIGS
    }
    print(json.dumps({"benchmark": "retargeting", "date": date.today().isoformat(),
                      "machine": f"{platform.machine()} Python {platform.python_version()}",
                      "summary": summary, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
