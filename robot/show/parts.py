"""Each rig's part of a show: its plan, trajectory, feasibility verdict and options (`prepare_part`);
the show of that part on its own bus (`part_show`); and the report it ends with (`part_result`, printed in
short on stdout: a headline — on the beat or not — then the figures with their units)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from midi_dancer.planner.motion import MotionPlan, plan_song
from midi_dancer.planner.music import Song
from midi_dancer.planner.style import Style

from ..perform import PerformOptions, perform
from ..perform.analysis import analyse_recording, motion_record
from ..rig import Rig
from ..rig.feedforward import compensation_advice
from ..rig.retarget import RetargetReport, retarget, style_for_rig
from ..rig.trajectory import JointTrajectory
from ..rig.verdict import Verdict, feasibility_verdict
from ..safety import SafetyOptions
from ..sim import SimProcess
from .request import ShowRequest
from .session import bus_session, outcome, print_busy_machine, save_record, stall_summary


@dataclass
class Part:
    """One rig's share of the show: its plan, trajectory and options, and (once run) its simulator."""

    rig: Rig
    song: Song
    plan: MotionPlan
    trajectory: JointTrajectory
    retarget_report: RetargetReport
    options: PerformOptions
    verdict: Verdict
    server: SimProcess | None = None  # the simulator it ran on (with `sim`), once started
    record_problem: str | None = None  # why its record could not be written, if it could not
    notes: list[str] = field(default_factory=list)  # what its preparation said (printed by the caller)


def prepare_part(song: Song, rig: Rig, style: Style, request: ShowRequest, shared: bool,
                 style_name: str | None = None, progress: Callable[[float], None] | None = None) -> Part:
    """One rig's plan, trajectory and options; `shared`: it will perform on a timeline (dense frames);
    `progress` is told the share of the retarget done. Its `notes` say the feasibility verdict (`style_name`
    shapes its advice) and what was chosen for it, for the caller to print."""
    plan = plan_song(song, style_for_rig(style, rig), request.melody_track, request.rhythm_track)
    trajectory, retarget_report = retarget(plan, rig, progress)
    verdict = feasibility_verdict(retarget_report, style_name)
    notes = [f"{rig.name}: {verdict.line()}"]
    streaming = "dense" if shared else (request.stream or rig.streaming)
    if shared and rig.streaming == "profiled" and not request.stream:
        notes.append(f"{rig.name}: dense streaming (its rig file's profiled streaming is timed at the song's own "
                     "tempo, not a shared timeline's)")
    advice = compensation_advice(rig, request.latency_compensation, ideal_servos=request.sim and not request.physics)
    if advice:
        notes.append(f"{rig.name}: {advice}")
    options = PerformOptions(streaming=streaming, latency_compensation=request.latency_compensation,
                             audio_offset_s=request.audio_offset_s, safety=SafetyOptions(hold=request.hold))
    return Part(rig, song, plan, trajectory, retarget_report, options, verdict, notes=notes)


def part_show(part: Part, request: ShowRequest, stop, music, timeline, first: bool,
              from_s: float = 0.0) -> Callable[[], Any]:
    """The show of one rig on its own bus (the simulator's truth kept with `sim`, for the report), from
    song time `from_s` (on a timeline): a function that runs it and returns its performance report."""
    rig, plan, song = part.rig, part.plan, part.song

    def show():
        faults = request.faults if first else None  # (several rigs: the first rig's simulator gets the faults)
        with bus_session(rig, request.port, request.sim, faults, record=request.sim,
                         physics=request.physics, variant=request.variant) as (bus, server):
            part.server = server
            where = server.path + " (simulated)" if server else bus.port.getPortName()
            print(f"{song.source} → {rig.name} on {where}, {part.options.streaming} streaming at "
                  f"{rig.control_hz:g} Hz, {plan.duration_s:.1f} s" + (", on the Link session" if request.link else ""),
                  file=sys.stderr)
            live_line = first and request.progress and sys.stderr.isatty()  # a log or a pipe gets no `\r` line
            progress = _progress_printer(plan, song.grid) if live_line else None
            try:
                return perform(bus, part.trajectory, plan.key_times_s, part.options, stop=stop, music=music,
                               progress=progress, timeline=timeline, from_s=from_s)
            finally:
                if progress is not None:
                    print(file=sys.stderr)

    return show


def part_result(song: Song, part: Part, report, failure, request: ShowRequest, link_figures: dict | None,
                from_start: bool = True) -> dict:
    """One rig's report: how it ended, its figures, the simulator's truth (with --sim), printed in short."""
    rig, plan, trajectory = part.rig, part.plan, part.trajectory
    result = {"source": song.source, "rig": rig.name, **outcome(report, failure),
              "retarget": {"limited_samples": part.retarget_report.limited_samples,
                           "worst_speed_ratio": round(part.retarget_report.worst_speed_ratio, 4),
                           "verdict": part.verdict.as_dict()}}
    if link_figures is not None:
        result["link"] = link_figures
    server = part.server
    if server is not None and server.recording is not None:  # the simulator has stopped: its record is complete
        part.record_problem = save_record(request.record_path(rig), server)
        if report is not None and link_figures is None and from_start:  # (on Link: the session's clock)
            result["simulated"] = analyse_recording(rig, trajectory, plan.beat_times, server.recording, report,
                                                    server.started_at)
        result["simulated"] = {**result.get("simulated", {}), "stalls": stall_summary(server),
                               "realtime": server.realtime}
    if report is not None:
        print_report(result)
        result["motion"] = motion_record(rig, trajectory, report, song.grid.seconds,  # for `midi-dancer report`
                                         plan.beat_times)
    return result


ON_BEAT_MS = 30.0  # arriving at a beat stop within this (median, either way) reads as on the beat
ON_BEAT_P95_MS = 60.0  # … and no beat further off than this (p95)


def beat_headline(arrival: dict) -> str:
    """"on the beat" or "N ms late/early", from the wrist's arrival at the plan's beat stops (`beat_arrival`)."""
    late, p95 = arrival["late_median_ms"], arrival["error_p95_ms"]
    verdict = ("on the beat" if abs(late) <= ON_BEAT_MS and p95 <= ON_BEAT_P95_MS
               else f"{abs(late):.0f} ms {'late' if late > 0 else 'early'}" if abs(late) > ON_BEAT_MS
               else "on the beat on the whole, some beats far off")
    return (f"{verdict}: the wrist reaches the plan's {arrival['beats']} beat stops {late:+.0f} ms from the "
            f"beat (median; 95 % within {p95:.0f} ms; within {ON_BEAT_MS:.0f} ms reads as on the beat)")


def print_report(result: dict) -> None:
    """A short summary on stdout (the whole report with --report FILE.json): a headline, then the figures
    under it with their units."""
    sim = result.get("simulated") or {}
    arrival = sim.get("arrival", {})
    print(f"performed {result['source']} on {result['rig']}: {result['ended']}"
          + (f" — {beat_headline(arrival)}" if arrival.get("beats") else ""))
    if "fidelity_rms_deg" in sim:
        worst = max(sim["fidelity_rms_deg"].items(), key=lambda kv: kv[1])
        print(f"  servos (simulated truth): within {worst[1]:.2f}° RMS of the plan (worst joint {worst[0]}; "
              f"under 1° is close), bus load {sim['bus_load']:.1%}")
    print(f"  bus: {result['frames']} frames ({result['streaming']} streaming, compensation "
          f"{result.get('compensation', 'none')}), comm errors {result['comm_errors']}, max temperature "
          f"{max(result['max_temperature_c'].values(), default=0)} °C")
    print(f"  timing: overruns {result['overruns']}, deadline jitter p50 {result['jitter_p50_ms']:.2f} ms "
          f"p99 {result['jitter_p99_ms']:.2f} ms")
    if "beats" in sim:
        b = sim["beats"]
        print(f"  motion beats against the music's (every wrist stop, not only the plan's): alignment score "
              f"{b['bas_music']:.3f} over music beats / {b['bas_motion']:.3f} over motion beats (1: all on a "
              f"beat), nearest-stop error median {b['error_median_ms']:.0f} ms, p95 {b['error_p95_ms']:.0f} ms")
    print_busy_machine(result, sim.get("stalls"))


def _progress_printer(plan, grid):
    segments = plan.keys.segment
    state = {"last": -1.0}

    def show(t: float, report) -> None:
        if t - state["last"] < 0.5:
            return
        state["last"] = t
        beat_index = max(int(np.searchsorted(grid.seconds, t, side="right")) - 1, 0)
        bar = int(np.sum(grid.bar_seconds <= t))
        bar_start = int(np.searchsorted(grid.seconds, grid.bar_seconds[max(bar - 1, 0)], side="left"))
        beat_in_bar = beat_index - bar_start + 1
        key = int(np.searchsorted(plan.keys.times_s, t, side="right")) - 1
        segment = int(segments[max(key, 0)]) + 1
        health = "ok" if report.comm_errors == 0 else f"{report.comm_errors} comm errors"
        print(f"\r{t:6.1f}/{plan.duration_s:.1f} s  bar {bar} beat {beat_in_bar}  "
              f"segment {segment}/{len(plan.segmentation)}  bus {health}  ", end="", file=sys.stderr, flush=True)

    return show
