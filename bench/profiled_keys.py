"""Profiled streaming's beat on twins the controller does not know, replayed in simulated time
(devtools/replay.py): the commands perform sends today, against two ways of placing them that issue 32
asks about — each command's piece ended LEAD before its key (the servos' lag), and the goals corrected
by the model's own predicted shaft (iterative learning on the rig file's twin: replay the commands on
the model, move each goal by GAIN × what the shaft missed the plan by at the piece's end, repeat).

For each variant a copy of upper-body-8 is calibrated first (`calibrate --latency --sim --physics
--variant SEED`, as bench/variants.py), so the model is what a user's calibrated rig file says; the
commands are then replayed on the variant's twin, which the model does not know. Beat arrival as
bench/variants.py (robot/perform/analysis.py `beat_arrival`: within 3 mm of each beat's planned pose).
Prints JSON. Run: `.venv/bin/python bench/profiled_keys.py` (~3 minutes: the reel's first 40 s, the
rig file's own twin and variants 1 and 8).
"""

from __future__ import annotations

import argparse
import dataclasses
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
from variants import SONGS, calibrated_rig  # noqa: E402

from devtools.replay import replay_profiled, tracking_figures  # noqa: E402

FIGURES = ("arrival_arrived", "arrival_error_median_ms", "arrival_error_p95_ms", "fidelity_worst_deg")


def planned(rig, song_path: Path, seconds: float):
    """(the plan, its trajectory cut to `seconds`, the frames (ticks) perform compensates for profiled
    streaming), as perform makes them."""
    from midi_dancer.planner.music.song import load_song
    from midi_dancer.planner.style import preset
    from midi_dancer.robot.rig.feedforward import compensated_frames
    from midi_dancer.robot.rig.trajectory import JointTrajectory
    from midi_dancer.robot.show.parts import prepare_part
    from midi_dancer.robot.show.request import ShowRequest

    part = prepare_part(load_song(str(song_path)), rig, preset("default"), ShowRequest(sim=True), shared=False)
    keep = part.trajectory.times_s <= seconds
    trajectory = JointTrajectory(part.trajectory.times_s[keep], part.trajectory.names,
                                 part.trajectory.angles_rad[keep], part.trajectory.rate_hz)
    frames, _ = compensated_frames(rig, trajectory, profiled=True)
    return part.plan, trajectory, frames


def figures(rig, plan, trajectory, commands, variant) -> dict:
    t, angles = replay_profiled(rig, commands, physics=True, variant=variant)
    found = tracking_figures(rig, trajectory, np.asarray(plan.beat_times), t, angles)
    return {k.removeprefix("arrival_"): round(float(found[k]), 3) for k in FIGURES}


def learned(rig, trajectory, commands, gain: float):
    """The commands with each goal moved by `gain` × what the model's shaft (the rig file's twin) missed
    the plan by at the end of the command's piece."""
    plan_ticks = trajectory.to_ticks(rig).astype(np.float64)
    ends = np.array([c.t_s for c in commands][1:] + [float(trajectory.times_s[-1])])
    wanted = np.stack([np.interp(ends, trajectory.times_s, plan_ticks[:, j]) for j in range(plan_ticks.shape[1])], 1)
    t, angles = replay_profiled(rig, commands, physics=True)
    shaft_ticks = np.stack([j.to_ticks(np.clip(angles[:, i], *j.limits_rad)) for i, j in enumerate(rig.joints)], 1)
    shaft = np.stack([np.interp(ends, t, shaft_ticks[:, j]) for j in range(shaft_ticks.shape[1])], 1)
    low, high = np.array([j.tick_limits() for j in rig.joints]).T
    return [dataclasses.replace(c, goal_ticks=np.clip(np.rint(c.goal_ticks + gain * (wanted[i] - shaft[i])), low,
                                                      high).astype(np.int64)) for i, c in enumerate(commands)]


def main() -> None:
    from midi_dancer.robot.perform.profiled import profile_commands
    from midi_dancer.robot.rig import load_rig

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="1,8", help="the variants (besides the rig file's own twin)")
    parser.add_argument("--seconds", type=float, default=40.0, help="how much of the reel")
    parser.add_argument("--leads-ms", default="20,46", help="the LEADs tried")
    parser.add_argument("--iterations", type=int, default=2, help="learning iterations on the model")
    parser.add_argument("--gain", type=float, default=1.0)
    args = parser.parse_args()
    rows = []
    for seed in [None, *(int(s) for s in args.seeds.split(","))]:
        with tempfile.TemporaryDirectory() as folder:
            path, calibration = calibrated_rig(Path(folder), seed)
            rig = load_rig(str(path))
        plan, trajectory, frames = planned(rig, SONGS[0], args.seconds)
        keys = np.asarray(plan.key_times_s)
        today = profile_commands(trajectory.times_s, frames, keys)
        row = {"variant": seed, **calibration, "today": figures(rig, plan, trajectory, today, seed)}
        for lead_ms in (float(x) for x in args.leads_ms.split(",")):
            led = profile_commands(trajectory.times_s, frames, keys - lead_ms / 1000.0)
            row[f"lead_{lead_ms:g}_ms"] = figures(rig, plan, trajectory, led, seed)
        commands = today
        for iteration in range(1, args.iterations + 1):
            commands = learned(rig, trajectory, commands, args.gain)
            row[f"learned_{iteration}"] = figures(rig, plan, trajectory, commands, seed)
        print(json.dumps(row), file=sys.stderr, flush=True)
        rows.append(row)
    print(json.dumps({"date": date.today().isoformat(), "machine": platform.machine(), "song": SONGS[0].name,
                      "seconds": args.seconds, "gain": args.gain, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
