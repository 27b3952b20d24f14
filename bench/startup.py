"""How long the command takes to start: `midi-dancer --version`, `--help`, and `tracks` and `melody` on the
bundled song (wall time, median of 7 runs, bytecode cached), against a bare Python start in the same run.
Prints JSON.

Run: `.venv/bin/python bench/startup.py` (about 20 seconds).
"""

from __future__ import annotations

import json
import platform
import statistics
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

COMMAND = str(Path(__file__).resolve().parents[1] / ".venv" / "bin" / "midi-dancer")
RUNS = 7


def wall_s(command: list[str]) -> float:
    """The median wall time of `command` (s) over RUNS runs, after one to warm the caches."""
    subprocess.run(command, capture_output=True, check=True)
    times = []
    for _ in range(RUNS):
        began = time.perf_counter()
        subprocess.run(command, capture_output=True, check=True)
        times.append(time.perf_counter() - began)
    return round(statistics.median(times), 3)


def main() -> None:
    print(json.dumps({"date": date.today().isoformat(), "machine": platform.machine(),
                      "python_bare_s": wall_s([sys.executable, "-c", "pass"]),
                      "version_s": wall_s([COMMAND, "--version"]),
                      "help_s": wall_s([COMMAND, "--help"]),
                      "tracks_s": wall_s([COMMAND, "tracks"]),
                      "melody_s": wall_s([COMMAND, "melody"])}, indent=2))


if __name__ == "__main__":
    main()
