"""Accuracy of the automatic melody-track choice on the real songs present on this machine.

Prints JSON: per-file results and the overall accuracy. Truth per file: tests/track_truth.py.
Run: `.venv/bin/python bench/tracks.py` (or `make bench`).
"""

from __future__ import annotations

import json
import platform
import sys
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: devtools/

from devtools.track_truth import NO_TRUTH, available_songs, judge_choice, truth_songs  # noqa: E402


def main() -> None:
    results = [judge_choice(path) for path in truth_songs()]
    correct = sum(r["correct"] for r in results)
    print(json.dumps({
        "benchmark": "melody track choice",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}",
        "songs_found": len(available_songs()),
        "songs_judged": len(results),
        "songs_without_truth": sorted(p.name for p in available_songs() if p.name in NO_TRUTH),
        "correct": correct,
        "accuracy": round(correct / len(results), 4) if results else None,
        "misses": [r for r in results if not r["correct"]],
        "results": results,
    }, indent=2))


if __name__ == "__main__":
    main()
