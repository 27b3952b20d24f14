"""A show on an Ableton Link session, rehearsed: a Link peer acting as the DAW (this process) and robot
processes (`midi-dancer perform --sim --link`, each with its simulated bus), all inside a private
network namespace that has only loopback — Link discovers peers by multicast on every interface, and a
test must never talk on the machine's real network.

`python -m tests.link_show OUT_DIR [options]` must itself run in the namespace (`in_private_network`
wraps a command so). The DAW waits until every robot holds its start pose, starts its transport on a
bar line, changes the tempo after `--change-after` bars and stops the transport `--stop-after` bars
later; meanwhile it samples its own beat every 2 ms. Then, from each simulator's 1 kHz truth: the
time the right wrist arrives at each beat's pose (within 3 mm, as the perform report's arrival) on
the monotonic clock the processes share; the plan's own arrival placed on the DAW's timeline as it
ran; the offset of each robot's arrivals from the first robot's, and how late the first robot's are
before, in the first bar after, and after the first bar after the tempo change. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

PRIVATE_NETWORK = ("unshare", "--net", "sh", "-c",
                   'ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"')
ARRIVED_MM = 3.0  # the wrist has arrived at a beat's pose this close to it (as robot/perform/analysis.py)
ARRIVAL_WINDOW_S = 0.15  # looked for this long either side of when it is due
FRAME_MS = 10.0  # a 100 Hz control frame


def in_private_network(command: list[str]) -> list[str]:
    """`command` run in a new network namespace with only loopback up (multicast routed on it)."""
    return [*PRIVATE_NETWORK, *command]


def private_network_unavailable() -> str | None:
    """Why a private network namespace cannot be made here (None when it can)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "no unshare or ip command (util-linux, iproute2)"
    try:
        done = subprocess.run(in_private_network(["true"]), capture_output=True, timeout=20, text=True)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unshare --net failed ({exc})"
    return None if done.returncode == 0 else f"unshare --net is not allowed here ({done.stderr.strip()[:80]})"


class BeatLog:
    """The DAW's own (monotonic s, beat) every 2 ms, on a thread: its timeline as it really ran."""

    def __init__(self, session) -> None:
        self.session, self.samples, self._stop = session, [], threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            state = self.session.state()
            self.samples.append((state.at_s, state.beat))
            time.sleep(0.002)

    def close(self) -> np.ndarray:
        self._stop.set()
        self._thread.join()
        return np.array(self.samples)


def robot_command(song: str, rig: str, out: Path, name: str) -> list[str]:
    return [sys.executable, "-m", "midi_dancer.robot.cli", "perform", *([song] if song else []), "--sim", "--no-music", "--quiet",
            "--link", "--rig", rig, "--record", str(out / f"{name}.npz"), "--report", str(out / f"{name}.json")]


def wait_for_line(process: subprocess.Popen, text: str, timeout_s: float, lines: list[str]) -> None:
    """Read the process's stderr into `lines` until one holds `text`; then keep reading on a thread."""
    deadline = time.monotonic() + timeout_s
    for line in process.stderr:
        lines.append(line)
        if text in line:
            break
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {text!r} in time: {''.join(lines)[-500:]}")
    else:
        raise RuntimeError(f"the robot ended before {text!r}: {''.join(lines)[-800:]}")
    threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True).start()


def wait_bars(session, bars: float) -> float:
    """Wait for the bar line `bars` bars on from the next one (1: the next); returns when it came (monotonic s)."""
    state = session.state()
    beat = state.next_bar(state.at_s) + (bars - 1) * state.quantum
    while state.beat < beat:
        time.sleep(min(0.005, max(0.0, state.time_of_beat(beat) - state.at_s)))
        state = session.state()
    return time.monotonic()


def true_wrist(rig_path: str, record: Path) -> tuple[np.ndarray, np.ndarray]:
    """(monotonic s, right-wrist positions (k, 3) mm) from a simulator's 1 kHz record."""
    from midi_dancer.robot.perform.analysis import true_angles, wrist_path
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.sim.record import load_recording

    rig = load_rig(rig_path)
    recording = load_recording(record)
    t, angles, names = true_angles(rig, recording, -float(recording["started_at_s"]))
    return t, wrist_path(rig, angles, names)


def planned_arrivals(song_path: str, rig_path: str):
    """The plan's beats: (song s the planned wrist arrives at each beat's pose, those poses (n, 3) mm),
    planned and retargeted as perform does; and the song."""
    from midi_dancer.planner.music import song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.planner.music.song import load_song
    from midi_dancer.planner.style import preset
    from midi_dancer.robot.perform.analysis import wrist_path
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.show.parts import prepare_part
    from midi_dancer.robot.show.request import ShowRequest

    rig = load_rig(rig_path)
    song = load_song(song_path) if song_path else song_from_midi(demo_midi())
    part = prepare_part(song, rig, preset("default"), ShowRequest(sim=True, link=True), shared=True)  # as perform
    plan, trajectory = part.plan, part.trajectory
    t = trajectory.times_s
    path = wrist_path(rig, trajectory.angles_rad, list(trajectory.names))
    arrivals, poses = [], []
    for beat in plan.beat_times:
        pose = path[min(int(np.searchsorted(t, beat)), len(t) - 1)]
        arrived = arrival(t, path, pose, beat - ARRIVAL_WINDOW_S, beat + ARRIVAL_WINDOW_S)
        if np.isfinite(arrived):
            arrivals.append(arrived)
            poses.append(pose)
    return np.array(arrivals), np.array(poses), song


def arrival(t: np.ndarray, path: np.ndarray, pose: np.ndarray, begin: float, end: float) -> float:
    """The first time in [begin, end] the path comes within ARRIVED_MM of `pose` (NaN if it never does)."""
    inside = (t >= begin) & (t <= end)
    near = np.linalg.norm(path[inside] - pose, axis=1) <= ARRIVED_MM
    return float(t[inside][near.argmax()]) if near.any() else float("nan")


def on_daw_timeline(song_s: np.ndarray, song, report: dict, daw: np.ndarray) -> np.ndarray:
    """When (monotonic s) song times came on the DAW's timeline as it ran: the song's first bar on the
    DAW bar line the robot started on, a quarter note of the song a beat of the DAW (NaN outside it)."""
    from midi_dancer.robot.timing.timeline import SongBeats

    times, beats = daw[:, 0], daw[:, 1]
    song_beats = SongBeats.of(song)
    quantum = report["link"]["quantum"]
    start = round(float(np.interp(report["performance_start"], times, beats)) / quantum) * quantum
    planned = start + np.array([song_beats.quarters_at(s) for s in song_s]) - song_beats.first_bar_quarter
    return np.where((planned > beats[0]) & (planned < beats[-1]), np.interp(planned, beats, times), np.nan)


def true_arrivals(t: np.ndarray, path: np.ndarray, poses: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """When the true wrist arrived at each beat's pose, looked for around its expected time (monotonic s)."""
    return np.array([arrival(t, path, pose, when - ARRIVAL_WINDOW_S, when + ARRIVAL_WINDOW_S)
                     if np.isfinite(when) else np.nan for pose, when in zip(poses, expected, strict=True)])


def percentile(values: np.ndarray, q: float, signed: bool = False) -> float | None:
    """The q-th percentile of |values| (of the values, `signed`), None for none."""
    return round(float(np.percentile(values if signed else np.abs(values), q)), 2) if len(values) else None


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--song", default="")
    parser.add_argument("--rig", action="append", required=True)
    parser.add_argument("--tempo", type=float, default=120.0)
    parser.add_argument("--change-to", type=float, default=90.0)
    parser.add_argument("--change-after", type=float, default=6, help="bars")
    parser.add_argument("--stop-after", type=float, default=4, help="bars after the change")
    parser.add_argument("--again", action="store_true", help="analyse the rehearsal already in OUT")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [f"robot{i + 1}" for i in range(len(args.rig))]
    if not args.again:
        rehearse(args, out, names)
    print(json.dumps(analyse(args, out, names)))
    return 0


def rehearse(args: argparse.Namespace, out: Path, names: list[str]) -> None:
    """The show: the DAW's session, the robots, play, the tempo change, stop; the DAW's timeline and its
    moments into OUT (daw.npy, daw.json), each robot's record and report."""
    from midi_dancer.robot.timing.link import LinkSession

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with LinkSession(args.tempo, 4.0) as daw:
        time.sleep(1.0)  # the DAW's session is up before any robot joins: they take its tempo
        robots = [subprocess.Popen(robot_command(args.song, rig, out, name), stderr=subprocess.PIPE, text=True,
                                   stdout=subprocess.DEVNULL, env=env) for rig, name in zip(args.rig, names, strict=True)]
        logs: list[list[str]] = [[] for _ in robots]
        try:
            for robot, lines in zip(robots, logs, strict=True):
                wait_for_line(robot, "waiting for the session to play", 120, lines)
            log = BeatLog(daw)
            played = wait_bars(daw, 1)
            daw.set_playing(True)
            wait_bars(daw, args.change_after)
            daw.set_tempo(args.change_to)
            changed = time.monotonic()
            stopped = wait_bars(daw, args.stop_after)
            daw.set_playing(False)
            for robot in robots:
                robot.wait(timeout=60)
            np.save(out / "daw.npy", log.close())
            for name, lines in zip(names, logs, strict=True):
                (out / f"{name}.log").write_text("".join(lines))
        finally:
            for robot in robots:
                if robot.poll() is None:
                    robot.kill()
    (out / "daw.json").write_text(json.dumps({"played": played, "changed": changed, "stopped": stopped}))


def analyse(args: argparse.Namespace, out: Path, names: list[str]) -> dict:
    """The figures of a rehearsal in OUT (module docstring)."""
    result: dict = {}
    daw_timeline = np.load(out / "daw.npy")
    moments = json.loads((out / "daw.json").read_text())
    played, changed, stopped = moments["played"], moments["changed"], moments["stopped"]
    reports = [json.loads((out / f"{name}.json").read_text()) for name in names]
    song_arrivals, poses, song = planned_arrivals(args.song, args.rig[0])
    beats = on_daw_timeline(song_arrivals, song, reports[0], daw_timeline)
    stops = [true_arrivals(*true_wrist(rig, out / f"{name}.npz"), poses, beats)
             for rig, name in zip(args.rig, names, strict=True)]
    for i in range(1, len(stops)):
        both = np.isfinite(stops[i] - stops[0])
        offsets = (stops[i] - stops[0])[both] * 1000.0
        worst = int(np.argmax(np.abs(offsets))) if len(offsets) else None
        result[f"{names[i]}_offset_ms"] = {"beats": len(offsets), "median": percentile(offsets, 50, signed=True),
                                           "p95_abs": percentile(offsets, 95), "max_abs": percentile(offsets, 100),
                                           "within_frame": round(float(np.mean(np.abs(offsets) <= FRAME_MS)), 3)
                                           if len(offsets) else None,
                                           "worst_at_s_after_play": None if worst is None
                                           else round(float(beats[both][worst] - played), 3)}
    late = (stops[0] - beats) * 1000.0
    bar_after_s = 4 * 60.0 / args.change_to
    phases = {"before": (played, changed), "first_bar_after": (changed, changed + bar_after_s),
              "after_first_bar": (changed + bar_after_s, stopped)}
    change = {"from_bpm": args.tempo, "to_bpm": args.change_to}
    for phase, (begin, end) in phases.items():
        inside = (beats >= begin) & (beats < end) & np.isfinite(late)
        mine = late[inside]
        worst = int(np.argmax(np.abs(mine))) if len(mine) else None
        change[phase] = {"beats": len(mine), "late_median_ms": percentile(mine, 50, signed=True),
                         "error_max_ms": percentile(mine, 100),
                         "worst": None if worst is None else {"late_ms": round(float(mine[worst]), 2),
                                                              "at_s_after_play": round(float(beats[inside][worst]
                                                                                             - played), 3)},
                         "not_arrived": int(np.sum((beats >= begin) & (beats < end) & ~np.isfinite(late)))}
    result["tempo_change"] = change
    result["robots"] = [{"ended": r["ended"], "exit_code": r["exit_code"], "frames": r["frames"],
                         "speed_limited_frames": r["speed_limited_frames"], "overruns": r["overruns"],
                         "dropped_frames": r["dropped_frames"],
                         "sim_stall_max_ms": r.get("simulated", {}).get("stalls", {}).get("max_ms", 0.0),
                         "realtime": r["realtime"], "start_beat": r["link"]["start_beat"],
                         "tempo_bpm": r["link"]["tempo_bpm"]}
                        for r in reports]
    return result


if __name__ == "__main__":
    sys.exit(main())
