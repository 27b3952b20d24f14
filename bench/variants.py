"""On the beat on a robot the controller does not know: `perform --sim --physics --variant SEED` as a
user runs it, for twin variants whose friction, payload, masses, supply and motor constants differ from
the rig file (robot/sim/variant.py), against the rig file's own twin — per compensation and streaming.

Per run (from the `--report` JSON, the simulator's truth): beat arrival (when the true wrist comes within
3 mm of each beat's planned pose, against when the plan does: median and p95 of |true − planned|, the
median lateness, the share of beats reached), the worst joint's fidelity RMS, frames dropped. Medians
over the variants. Prints JSON.

`calibrated`: a copy of the rig file is calibrated on the variant first (`calibrate --latency --sim
--physics --variant SEED`: latency, tracking lag, the model's friction and payload, and the compensation it
then chooses), and the show uses the file's own compensation, as a user's would after calibrating.

Run: `.venv/bin/python bench/variants.py` (5 variants × 1 song × 3 compensations, dense: ~20 minutes —
songs play in real time); `--seeds 0-9 --songs 3 --streams dense,profiled` for the issue's whole table.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SONGS = [ROOT.parent / "shared" / "midi" / name for name in (
    "ryansMammoth__ArkansasTravellerReel_arranged.mid", "mozart__k545.mid", "joplin__maple_leaf_rag.mid")]
COMMAND = [str(ROOT / ".venv" / "bin" / "midi-dancer")]


def seeds(text: str) -> list[int | None]:
    """"0-4" or "1,3,7"; the rig file's own twin (None) first."""
    if "-" in text:
        low, high = (int(x) for x in text.split("-"))
        chosen = list(range(low, high + 1))
    else:
        chosen = [int(x) for x in text.split(",") if x]
    return [None, *chosen]


def planned_show(rig, song: Path, seconds: float):
    """(plan, trajectory cut to `seconds`) of `song` on `rig`, as perform plans them (default style)."""
    from midi_dancer.planner.music.song import load_song
    from midi_dancer.planner.style import preset
    from midi_dancer.robot.show.parts import prepare_part
    from midi_dancer.robot.show.request import ShowRequest

    part = prepare_part(load_song(str(song)), rig, preset("default"), ShowRequest(sim=True, physics=True),
                        shared=False)
    return part.plan, part.trajectory.until(seconds)


def calibrated_rig(folder: Path, seed: int | None) -> tuple[Path, dict]:
    """A copy of the default rig after `calibrate --latency` on the variant (as a user calibrates their
    robot), and what the calibration wrote."""
    from midi_dancer.robot.rig import CALIBRATION_DIR, load_rig

    path = folder / "my-rig.toml"
    shutil.copy(CALIBRATION_DIR / "upper-body-8.toml", path)
    command = [*COMMAND, "calibrate", "--latency", "--sim", "--physics", "--rig", str(path)]
    done = subprocess.run(command + (["--variant", str(seed)] if seed is not None else []), capture_output=True,
                          text=True, timeout=900)
    if done.returncode:
        raise RuntimeError(f"calibrate failed: {done.stderr.strip()[-300:]}")
    rig = load_rig(str(path))
    return path, {"compensation_written": rig.compensation, "friction": rig.load.friction,
                  "payload_kg": rig.load.payload_kg}


def run(song: Path, seed: int | None, compensation: str, stream: str) -> dict:
    """One show; `compensation` "calibrated": calibrate first, then perform with the rig file's own."""
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "report.json"
        command = [*COMMAND, "perform", str(song), "--sim", "--physics", "--stream", stream, "--no-music",
                   "--quiet", "--report", str(report)]
        calibration: dict = {}
        if compensation == "calibrated":
            rig_path, calibration = calibrated_rig(Path(folder), seed)
            command += ["--rig", str(rig_path)]
        else:
            command += ["--compensation", compensation]
        if seed is not None:
            command += ["--variant", str(seed)]
        done = subprocess.run(command, capture_output=True, text=True, timeout=900)
        if not report.exists():
            return {"exit_code": done.returncode, "error": done.stderr.strip().splitlines()[-1:]}
        data = json.loads(report.read_text())
    arrival, simulated = data["simulated"]["arrival"], data["simulated"]
    return {"exit_code": data["exit_code"], "arrived": arrival["arrived"],
            "error_median_ms": arrival["error_median_ms"], "error_p95_ms": arrival["error_p95_ms"],
            "late_median_ms": arrival["late_median_ms"],
            "fidelity_worst_deg": round(max(simulated["fidelity_rms_deg"].values()), 2),
            "dropped_frames": data.get("dropped_frames", 0), "compensation_used": data["compensation"],
            **calibration}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0-4", help="the variants (besides the rig file's own twin)")
    parser.add_argument("--songs", default="1", help="how many of the songs (1–3), or which (e.g. 2,3)")
    parser.add_argument("--compensations", default="lag,model,calibrated",
                        help="lag, model (as --compensation), calibrated (calibrate --latency first, then the "
                             "rig file's own)")
    parser.add_argument("--streams", default="dense")
    args = parser.parse_args()
    chosen = ([SONGS[int(k) - 1] for k in args.songs.split(",")] if "," in args.songs
              else SONGS[: int(args.songs)])
    rows = []
    for song in chosen:
        for stream in args.streams.split(","):
            for compensation in args.compensations.split(","):
                for seed in seeds(args.seeds):
                    row = {"song": song.name, "stream": stream, "compensation": compensation, "variant": seed,
                           **run(song, seed, compensation, stream)}
                    print(json.dumps(row), file=sys.stderr)
                    rows.append(row)
    summary = []
    for song in chosen:
        for stream in args.streams.split(","):
            for compensation in args.compensations.split(","):
                same = [r for r in rows if (r["song"], r["stream"], r["compensation"]) == (song.name, stream,
                                                                                           compensation)]
                own = next(r for r in same if r["variant"] is None)
                varied = [r for r in same if r["variant"] is not None and "arrived" in r]
                summary.append({
                    "song": song.name, "stream": stream, "compensation": compensation,
                    "rig_files_twin": {k: own.get(k) for k in ("arrived", "error_median_ms", "error_p95_ms")},
                    "variants": len(varied),
                    "variants_exit_0": sum(r["exit_code"] == 0 for r in same if r["variant"] is not None),
                    "median_arrived": statistics.median(r["arrived"] for r in varied) if varied else None,
                    "median_error_p95_ms": statistics.median(r["error_p95_ms"] for r in varied) if varied else None,
                    "worst_error_p95_ms": max(r["error_p95_ms"] for r in varied) if varied else None,
                    "median_late_ms": statistics.median(r["late_median_ms"] for r in varied) if varied else None,
                })
    print(json.dumps({"date": date.today().isoformat(), "machine": platform.machine(), "runs": rows,
                      "summary": summary}, indent=2))


if __name__ == "__main__":
    main()
