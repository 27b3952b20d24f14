"""Profiled streaming's beat on twins the controller does not know, replayed in simulated time
(devtools/replay.py): commands cut at the plan's keys only, against the pieces perform sends — also cut
wherever the servo's trapezoid would stray more than a tolerance from the compensated goals
(robot/perform/profiled.py, `PIECE_TOLERANCE_DEG`) — at a few tolerances, with the bus traffic each costs.

For each variant a copy of upper-body-8 is calibrated first (`calibrate --latency --sim --physics
--variant SEED`, as bench/variants.py), so the model is what a user's calibrated rig file says; the
commands are then replayed on the variant's twin, which the model does not know. Beat arrival as
bench/variants.py (robot/perform/analysis.py `beat_arrival`: within 3 mm of each beat's planned pose).
Prints JSON. Run: `.venv/bin/python bench/profiled_keys.py` (~3 minutes: the reel's first 40 s, the
rig file's own twin and variants 1 and 8); `--songs 2` for mozart k545.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from variants import SONGS, calibrated_rig, planned_show  # noqa: E402

from devtools.replay import replay_profiled, tracking_figures  # noqa: E402

FIGURES = ("arrival_arrived", "arrival_error_median_ms", "arrival_error_p95_ms", "fidelity_worst_deg")
KEYS_ONLY = 1e9  # a tolerance no piece exceeds: cut at the keys (and every second) only


def planned(rig, song_path: Path, seconds: float):
    """(the plan, its trajectory cut to `seconds`, the frames (ticks) perform compensates for profiled
    streaming), as perform makes them."""
    from midi_dancer.robot.rig.feedforward import compensated_frames

    plan, trajectory = planned_show(rig, song_path, seconds)
    frames, _ = compensated_frames(rig, trajectory, profiled=True)
    return plan, trajectory, frames


def figures(rig, plan, trajectory, frames, tolerance_deg: float, variant) -> dict:
    """Beat arrival and fidelity of the commands at `tolerance_deg` replayed on the variant's twin, and
    how many commands a second they are."""
    from midi_dancer.robot.perform.profiled import profile_commands

    commands = profile_commands(trajectory.times_s, frames, np.asarray(plan.key_times_s), tolerance_deg,
                                1.0 / rig.control_hz)
    t, angles = replay_profiled(rig, commands, physics=True, variant=variant, start_ticks=frames[0])
    found = tracking_figures(rig, trajectory, np.asarray(plan.beat_times), t, angles)
    seconds = float(trajectory.times_s[-1] - trajectory.times_s[0])
    return {"commands_per_s": round(len(commands) / seconds, 1),
            **{k.removeprefix("arrival_"): round(float(found[k]), 3) for k in FIGURES}}


def main() -> None:
    from midi_dancer.robot.rig import load_rig

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="1,8", help="the variants (besides the rig file's own twin)")
    parser.add_argument("--songs", default="1", help="which of bench/variants.py's songs (1-based, e.g. 1,2)")
    parser.add_argument("--seconds", type=float, default=40.0, help="how much of each song")
    parser.add_argument("--tolerances", default="keys,1.0,0.7", help="piece tolerances (deg); keys: keys only")
    args = parser.parse_args()
    tolerances = [KEYS_ONLY if x == "keys" else float(x) for x in args.tolerances.split(",")]
    rows = []
    for song in (SONGS[int(s) - 1] for s in args.songs.split(",")):
        for seed in [None, *(int(s) for s in args.seeds.split(","))]:
            with tempfile.TemporaryDirectory() as folder:
                path, calibration = calibrated_rig(Path(folder), seed)
                rig = load_rig(str(path))
            plan, trajectory, frames = planned(rig, song, args.seconds)
            row = {"song": song.name, "variant": seed, **calibration}
            for tolerance in tolerances:
                name = "keys_only" if tolerance == KEYS_ONLY else f"tolerance_{tolerance:g}_deg"
                row[name] = figures(rig, plan, trajectory, frames, tolerance, seed)
            print(json.dumps(row), file=sys.stderr, flush=True)
            rows.append(row)
    print(json.dumps({"date": date.today().isoformat(), "machine": platform.machine(), "seconds": args.seconds,
                      "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
