"""Memory and time of the offline commands on long songs: `plan`, `retarget`, `animate -o X.bvh`.

Goal ("Every bad input gets one line, and memory stays bounded by the work"): a song at the length cap
(6 hours) plans and retargets in < 500 MB of peak memory, and time grows linearly with the length.
A real song (the first of ../shared/midi, else the bundled demo) is laid end to end to 1 hour and to
5.5 hours; each command runs in its own process (peak RSS from wait4, wall time); the 1-hour run is the
in-run baseline: `time_ratio` = (time at 5.5 h / time at 1 h) / 5.5 is 1.0 for linear time.
The densest song the bounds allow is measured too (`dense`): 400,000 sixteenth notes at 480 BPM
(3.5 hours; the note cap is 500,000), `plan` and `retarget`.
Run: `.venv/bin/python bench/memory.py` (about 10 minutes). Prints JSON.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import mido

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from midi_dancer.planner.music.demo import demo_midi  # noqa: E402

from devtools.track_truth import available_songs  # noqa: E402

HOURS = (1.0, 5.5)
COMMANDS = {"plan": ["plan"], "retarget": ["retarget", "-o", "{tmp}/out.csv"],
            "animate": ["animate", "-o", "{tmp}/out.bvh"]}
GOAL_MB = 500


def long_song(source: mido.MidiFile, hours: float, path: Path) -> Path:
    """`source` repeated end to end (each track padded to the song's length) to about `hours`."""
    repeats = max(1, int(hours * 3600 / source.length))
    out = mido.MidiFile(type=source.type, ticks_per_beat=source.ticks_per_beat)
    for track in source.tracks:
        events = [m for m in track if m.type != "end_of_track"]
        length = sum(m.time for m in track)
        padding = length - sum(m.time for m in events)
        new = mido.MidiTrack()
        for _ in range(repeats):
            new.extend(events)
            if padding:
                new.append(mido.MetaMessage("text", text="", time=padding))
        out.tracks.append(new)
    out.save(path)
    return path


DENSE_NOTES = 400_000


def dense_song(path: Path) -> Path:
    """One melody track of DENSE_NOTES sixteenths at 480 BPM (3.5 hours), within every input bound."""
    tpq = 480
    track = mido.MidiTrack([mido.MetaMessage("track_name", name="Lead", time=0)])
    for k in range(DENSE_NOTES):
        track.append(mido.Message("note_on", note=48 + (k * 7) % 36, velocity=100, time=0))
        track.append(mido.Message("note_off", note=48 + (k * 7) % 36, time=tpq // 4))
    tempo = mido.MidiTrack([mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(480), time=0)])
    midi = mido.MidiFile(type=1, ticks_per_beat=tpq)
    midi.tracks.extend([tempo, track])
    midi.save(path)
    return path


def measure(argv: list[str]) -> dict:
    """Peak memory (MB) and wall time (s) of one CLI run in a child process."""
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=ROOT)
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.monotonic() - start
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{argv}: exit {proc.returncode}: {err.strip()}")
    return {"peak_mb": round(usage.ru_maxrss / 1024, 1), "seconds": round(elapsed, 2)}


def main() -> None:
    songs = available_songs()
    source = mido.MidiFile(songs[0], clip=True) if songs else demo_midi()
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for hours in HOURS:
            path = long_song(source, hours, Path(tmp) / f"long-{hours:g}h.mid")
            for name, argv in COMMANDS.items():
                command = [argv[0], str(path), *(a.format(tmp=tmp) for a in argv[1:])]
                results.setdefault(name, {})[f"{hours:g}h"] = measure(command)
        dense = dense_song(Path(tmp) / "dense.mid")
        for name in ("plan", "retarget"):
            argv = COMMANDS[name]
            results[name]["dense"] = measure([argv[0], str(dense), *(a.format(tmp=tmp) for a in argv[1:])])
    long_key, short_key = f"{HOURS[1]:g}h", f"{HOURS[0]:g}h"
    for name in results:
        r = results[name]
        r["time_ratio"] = round(r[long_key]["seconds"] / r[short_key]["seconds"] / (HOURS[1] / HOURS[0]), 2)
    print(json.dumps({
        "bench": "memory", "date": date.today().isoformat(), "python": platform.python_version(),
        "source": Path(songs[0]).name if songs else "bundled demo", "goal_peak_mb": GOAL_MB,
        "results": results,
        "plan_and_retarget_within_goal": all(results[c][long_key]["peak_mb"] < GOAL_MB for c in ("plan", "retarget")),
    }, indent=2))


if __name__ == "__main__":
    main()
