"""Live mode on the simulated bus: note → motion latency, and beat timing in react and delay modes.

For the demo song and the shortest real songs, the first CLIP_S seconds are played into the live loop
in real time (with MIDI clock, as a DAW sends it; the offline melody track on a channel of its own;
every note message moved by a random ±10 ms, as a player's, off the control grid), the
simulated bus running in a process of its own, as a real bus would:
- react mode (`--lookahead 0`): note-on arrival → the first Goal Position write that reflects it, p50
  and p99 over every melody note (goal: under one control period + 2 ms), and how long replans take;
  and note-on → the servo starting on it: when that write's last byte reached the simulated servos
  (the simulator's record: wire time included) plus the firmware's dead time (2 ms);
- beat timing of the true servo positions (the simulator's 1 kHz record): kinematic beats of the right
  wrist vs. the melody's beat notes as the audience hears them — the same measure as bench/perform —
  for react mode, `--delay` DELAY_MS, and, in the same run, the offline performance of the same clip.
Prints JSON. Run: `.venv/bin/python bench/live.py [--quick]` (a few minutes: songs play in real time).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
from datetime import date
from pathlib import Path

import mido
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.motion import plan_motion  # noqa: E402
from midi_dancer.planner.music import melody_of, pick_tracks, song_from_midi  # noqa: E402
from midi_dancer.planner.music.demo import demo_midi  # noqa: E402
from midi_dancer.planner.music.live_notes import Split  # noqa: E402
from midi_dancer.robot.bus.driver import DynamixelBus  # noqa: E402
from midi_dancer.robot.live.engine import LiveEngine, LiveOptions  # noqa: E402
from midi_dancer.robot.live.runner import run_live  # noqa: E402
from midi_dancer.robot.midi.inbox import ScriptedInbox  # noqa: E402
from midi_dancer.robot.midi.schedule import schedule_with_clock  # noqa: E402
from midi_dancer.robot.perform import PerformOptions, perform  # noqa: E402
from midi_dancer.robot.perform.analysis import beat_alignment, kinematic_beats, true_angles, wrist_speed  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.rig.retarget import retarget  # noqa: E402
from midi_dancer.robot.sim import SimProcess  # noqa: E402
from midi_dancer.robot.sim.servo import DEAD_TIME_S  # noqa: E402
from songs import available_songs  # noqa: E402

CLIP_S = 20.0
DELAY_MS = 1000.0
HUMAN_S = 0.010  # a note message arrives up to this far from its time in the file (zero mean)


def clips(count: int) -> list[tuple[str, mido.MidiFile]]:
    """The demo song and the `count` − 1 shortest real songs."""
    real = sorted(((p.name, mido.MidiFile(p, clip=True)) for p in available_songs()), key=lambda x: x[1].length)
    return [("demo", demo_midi()), *real[: count - 1]]


def beats_seen(rig, server: SimProcess, start_s: float, music_beats: np.ndarray, until_s: float) -> dict:
    """Beat timing of the true right-wrist motion in the stopped simulator's record; start_s: the
    monotonic time of performance time 0."""
    t, angles, names = true_angles(rig, server.recording, start_s - server.started_at)
    inside = (t >= 0) & (t <= until_s)
    motion = kinematic_beats(t[inside], wrist_speed(rig, t[inside], angles[inside], names))
    return {k: round(v, 4) for k, v in beat_alignment(music_beats, motion).items()}


def offline(song, rig) -> dict:
    melody = melody_of(song)
    melody = melody.entries(0, int(np.searchsorted(melody.onset_s, CLIP_S)))
    plan = plan_motion(melody)
    trajectory, _ = retarget(plan, rig)
    keys = plan.key_times_s
    with SimProcess(rig, record=True) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)
        try:
            report = perform(bus, trajectory, keys, PerformOptions())
        finally:
            bus.close()
    return beats_seen(rig, server, report.performance_start, plan.beat_times,
                      float(trajectory.times_s[-1]))


def melody_on_its_own_channel(midi: mido.MidiFile, song) -> tuple[mido.MidiFile, int]:
    """A copy of the song whose melody track (the offline choice) plays on a channel no other track uses,
    as a live rig would be wired (a keyboard, or the DAW's melody track, on its own channel)."""
    track, _, _ = pick_tracks(song)
    used = {m.channel for i, t in enumerate(midi.tracks) if i != track.index for m in t if hasattr(m, "channel")}
    channel = next(c for c in range(16) if c not in used and c != 9)
    out = mido.MidiFile(type=midi.type, ticks_per_beat=midi.ticks_per_beat)
    for i, t in enumerate(midi.tracks):
        out.tracks.append(mido.MidiTrack(m.copy(channel=channel) if i == track.index and hasattr(m, "channel") else m
                                         for m in t))
    return out, channel


def played_by_hand(schedule: list[tuple[float, mido.Message]], seed: int = 7) -> list[tuple[float, mido.Message]]:
    """The schedule as a player would send it: every note message moved by a random ±HUMAN_S (zero mean,
    the clock untouched). A file's notes fall on the 20 ms control grid (0.5 s at 120 BPM is 25
    periods), so each arrived just at a frame's deadline; a player's come at any phase of the period."""
    rng = np.random.default_rng(seed)
    moved = [(t + (rng.uniform(-HUMAN_S, HUMAN_S) if m.type in ("note_on", "note_off") else 0.0), m)
             for t, m in schedule]
    return sorted(moved, key=lambda item: item[0])


def live(midi, song, rig, delay_ms: float) -> dict:
    midi, channel = melody_on_its_own_channel(midi, song)
    schedule = played_by_hand([(t, m) for t, m in schedule_with_clock(midi) if t < CLIP_S])
    engine = LiveEngine(rig, options=LiveOptions(delay_s=delay_ms / 1000.0, idle_s=1.0),
                        split=Split(melody_channels=(channel,)))
    with SimProcess(rig, record=True) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)
        try:
            report = run_live(bus, engine, ScriptedInbox(schedule))
        finally:
            bus.close()
    melody = melody_of(song)
    heard = melody.onset_s[melody.is_beat & (melody.onset_s < CLIP_S - 0.5)] + delay_ms / 1000.0
    beats = beats_seen(rig, server, report.performance.performance_start, heard,
                       CLIP_S + delay_ms / 1000.0)
    return {"reflect_ms": report.reflect_ms, "servo_ms": note_to_servo_ms(report, server),
            "replan_ms": report.replan_ms, "overruns": report.performance.overruns,
            "jitter_p99_ms": round(report.performance.jitter_p99_ms, 3), "replans": report.replans,
            "melody_notes": report.melody_notes, **beats}


def note_to_servo_ms(report, server: SimProcess) -> list[float]:
    """Per reflected note: from its arrival to the reflecting Goal Position write's last byte reaching the
    servos (the simulator's instruction record) plus the firmware dead time, in ms."""
    rec = server.recording
    writes = rec["instr_t_s"][rec["instr_name"] == "sync_write"] + server.started_at  # monotonic arrival
    start = report.performance.performance_start
    out = []
    for arrival, written in report.reflected_at:
        k = int(np.searchsorted(writes, start + written - 0.001))
        if k < len(writes):
            out.append((writes[k] - (start + arrival) + DEAD_TIME_S) * 1000.0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="the demo song only")
    args = parser.parse_args()
    rig = load_rig("upper-body-8")
    rows, latencies, replans, servo = [], [], [], []
    for name, midi in clips(1 if args.quick else 3):
        song = song_from_midi(midi, name)
        row = {"song": name, "offline": offline(song, rig)}
        for mode, delay in (("react", 0.0), ("delay", DELAY_MS)):
            result = live(midi, song, rig, delay)
            if mode == "react":
                latencies.extend(result["reflect_ms"])
                servo.extend(result["servo_ms"])
                replans.extend(result["replan_ms"])
            row[mode] = {k: v for k, v in result.items() if k not in ("reflect_ms", "replan_ms", "servo_ms")}
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)
    lat = np.array(latencies)
    summary = {mode: {k: round(statistics.median(r[mode][k] for r in rows), 4)
                      for k in ("bas_music", "bas_motion", "error_median_ms", "error_p95_ms")}
               for mode in ("offline", "react", "delay")}
    print(json.dumps({
        "benchmark": "live mode on the simulated bus", "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}", "rig": rig.name,
        "control_period_ms": 1000.0 / rig.control_hz, "clip_s": CLIP_S, "delay_ms": DELAY_MS,
        "react_note_to_write_ms": {"notes": len(lat), "p50": round(float(np.percentile(lat, 50)), 2),
                                   "p99": round(float(np.percentile(lat, 99)), 2),
                                   "goal": 1000.0 / rig.control_hz + 2.0},
        "react_note_to_servo_ms": {"notes": len(servo), "p50": round(float(np.percentile(servo, 50)), 2),
                                   "p99": round(float(np.percentile(servo, 99)), 2)},
        "react_replan_ms": {"replans": len(replans), "p50": round(float(np.percentile(replans, 50)), 2),
                            "p90": round(float(np.percentile(replans, 90)), 2),
                            "p99": round(float(np.percentile(replans, 99)), 2)},
        "beat_timing_median": summary, "rows": rows,
    }, indent=2))


if __name__ == "__main__":
    main()
