"""`midi-dancer perform` (the main job) and `midi-dancer ports`."""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np
from midi_dancer.planner.errors import MidiDancerError
from midi_dancer.planner.motion import plan_song

from ..deadlines import DeadlineClock
from ..feedforward import COMPENSATIONS
from ..midi.player import MidiPlayer
from ..midi.ports import input_names, output_names
from ..midi.schedule import midi_schedule
from ..perform import PerformOptions, perform
from ..perform.analysis import analyse_recording, motion_record
from ..retarget import retarget, style_for_rig
from ..rig import Rig, load_rig
from ..safety import SafetyOptions
from ..stage.ensemble import first_failure, run_together
from ..stage.timeline import LinkTimeline, SharedStart, SongBeats
from ..verdict import Verdict, feasibility_verdict
from .common import add_song_command, midi_from_args, named_style
from .progress import ProgressLine
from .retarget import rig_paths
from .session import (
    add_bus_options,
    attempt,
    bus_session,
    check_sim_options,
    finish_show,
    outcome,
    print_busy_machine,
    save_record,
    stall_summary,
    stop_on_signals,
)
from .show_options import add_link_options, check_rig_ports, check_show_options, link_session, record_path
from .sound import add_audio_options, add_music_options, check_audio_options, open_music, write_audio


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "perform", "perform a song on the robot (or, with --sim, on the simulated bus)",
                              run_perform, style=True, json=False, several_styles=True)
    add_bus_options(parser, sim_help="dry run: start the simulated bus and perform on it",
                    quiet_help="no progress line", several_rigs=True)
    parser.add_argument("--stream", choices=("dense", "profiled"), help="streaming (default: the rig file's)")
    parser.add_argument("--compensation", choices=COMPENSATIONS,
                        help="how goals make up for the servos' tracking: lag (measured lags) or model (the rig's "
                             "physics; docs/performing.md) (default: the rig file's)")
    add_music_options(parser)
    add_audio_options(parser, soundfont=False)
    add_link_options(parser)

    ports = sub.add_parser("ports", help="list MIDI output and input ports (--serial: the serial ports)")
    kind = ports.add_mutually_exclusive_group()
    kind.add_argument("--serial", action="store_true",
                      help="the serial ports, with description and USB VID:PID (U2D2 / FTDI adapters marked)")
    kind.add_argument("--find", action="store_true",
                      help="find the servos' adapter: unplug it when asked, and its port is named")
    ports.set_defaults(handler=run_ports)


def run_ports(args: argparse.Namespace) -> int:
    if args.serial or args.find:
        return _serial_ports(args.find)

    try:
        outputs, inputs = output_names(), input_names()
    except Exception as exc:  # rtmidi.SystemError without ALSA/JACK
        raise MidiDancerError(f"no MIDI system available ({exc})") from None
    print("outputs: " + (", ".join(outputs) or "none"))
    print("inputs:  " + (", ".join(inputs) or "none"))
    return 0


def run_perform(args: argparse.Namespace) -> int:
    check_sim_options(args)
    check_audio_options(args, synth=True)
    check_show_options(args)
    rigs = [_rig(path, args) for path in rig_paths(args)]
    check_rig_ports(rigs, args)
    styles = _styles(args, len(rigs))
    midi, song = midi_from_args(args)
    write_audio(args, midi)  # before the show: the sound file of what the robot is about to dance
    shared = len(rigs) > 1 or args.link  # on a timeline: several rigs started together, or Link's
    port = open_music(args)  # (a sound driver asked for that cannot start is an error before the planning)
    try:
        parts = [prepare_part(song, rig, style, args, shared, name)
                 for rig, (name, style) in zip(rigs, styles, strict=True)]
        music = MidiPlayer(port, midi_schedule(midi), DeadlineClock(0.0)) if port is not None else None
        with link_session(args, song) as link, stop_on_signals() as stop:
            timeline = (LinkTimeline(link, SongBeats.of(song), len(rigs), args.link_start == "play",
                                     announce=lambda text: print(text, file=sys.stderr)) if link
                        else SharedStart(len(rigs)) if shared else None)
            shows = [part_show(part, args, stop, music if i == 0 else None, timeline, first=i == 0)
                     for i, part in enumerate(parts)]
            outcomes = run_together(shows, stop, [rig.name for rig in rigs]) if len(shows) > 1 else [attempt(shows[0])]
            link_figures = timeline.describe() if isinstance(timeline, LinkTimeline) else None
    finally:
        if port is not None:
            port.close()
    results = [part_result(song, part, report, failure, args, link_figures)
               for part, (report, failure) in zip(parts, outcomes, strict=True)]
    failure = first_failure(outcomes)
    if len(results) == 1:
        result = results[0]
    else:
        result = {"source": song.source, "exit_code": getattr(failure, "exit_code", 0),
                  "ended": results[0]["ended"] if failure is None else str(failure), "rigs": results}
    return finish_show(args.report, result, failure, [part.session.get("record_problem") for part in parts])


@dataclasses.dataclass
class Part:
    """One rig's share of the show: its plan, trajectory and options, and (once run) its simulator."""

    rig: Rig
    song: object
    plan: object
    trajectory: object
    retarget_report: object
    options: PerformOptions
    verdict: Verdict
    session: dict = dataclasses.field(default_factory=dict)


def _rig(path: str, args: argparse.Namespace) -> Rig:
    rig = load_rig(path)
    return dataclasses.replace(rig, compensation=args.compensation) if args.compensation else rig


def _styles(args: argparse.Namespace, rigs: int) -> list[tuple[str, object]]:
    """(name, style) for each rig."""
    names = args.style or ["default"]
    if len(names) not in (1, rigs):
        raise MidiDancerError(f"give --style once, or once per --rig ({rigs} rigs, {len(names)} styles)")
    return [(name, named_style(name)) for name in (names * rigs if len(names) == 1 else names)]


def prepare_part(song, rig: Rig, style, args: argparse.Namespace, shared: bool, style_name: str | None = None) -> Part:
    """One rig's plan, trajectory and options; `shared`: it will perform on a timeline (dense frames). The
    feasibility verdict (`style_name` shapes its advice) is printed on stderr."""
    plan = plan_song(song, style_for_rig(style, rig), args.melody_track, args.rhythm_track)
    with ProgressLine(f"retargeting for {rig.name}") as progress:
        trajectory, retarget_report = retarget(plan, rig, progress)
    verdict = feasibility_verdict(retarget_report, style_name)
    print(f"{rig.name}: {verdict.line()}", file=sys.stderr)
    streaming = "dense" if shared else (args.stream or rig.streaming)
    if shared and rig.streaming == "profiled" and not args.stream:
        print(f"{rig.name}: dense streaming (its rig file's profiled streaming is timed at the song's own tempo, "
              "not a shared timeline's)", file=sys.stderr)
    options = PerformOptions(streaming=streaming, latency_compensation=not args.no_latency,
                             audio_offset_s=args.audio_offset / 1000.0, safety=SafetyOptions(hold=args.hold))
    return Part(rig, song, plan, trajectory, retarget_report, options, verdict)


def part_show(part: Part, args: argparse.Namespace, stop, music, timeline, first: bool, from_s: float = 0.0):
    """The show of one rig on its own bus (the simulator's truth kept with --sim, for the report), from
    song time `from_s` (on a timeline)."""
    rig, plan, song = part.rig, part.plan, part.song

    def show():
        faults = args.faults if first else None  # (several rigs: the first rig's simulator gets the faults)
        with bus_session(rig, args.port, args.sim, faults, record=args.sim, physics=args.physics) as (bus, server):
            part.session["server"] = server
            where = server.path + " (simulated)" if server else bus.port.getPortName()
            print(f"{song.source} → {rig.name} on {where}, {part.options.streaming} streaming at "
                  f"{rig.control_hz:g} Hz, {plan.duration_s:.1f} s" + (", on the Link session" if args.link else ""),
                  file=sys.stderr)
            live_line = first and not args.quiet and sys.stderr.isatty()  # a log or a pipe gets no `\r` line
            progress = _progress_printer(plan, song.grid) if live_line else None
            try:
                return perform(bus, part.trajectory, plan.key_times_s, part.options, stop=stop, music=music,
                               progress=progress, timeline=timeline, from_s=from_s)
            finally:
                if progress is not None:
                    print(file=sys.stderr)

    return show


def part_result(song, part: Part, report, failure, args: argparse.Namespace, link_figures: dict | None,
                from_start: bool = True) -> dict:
    """One rig's report: how it ended, its figures, the simulator's truth (with --sim), printed in short."""
    rig, plan, trajectory = part.rig, part.plan, part.trajectory
    result = {"source": song.source, "rig": rig.name, **outcome(report, failure),
              "retarget": {"limited_samples": part.retarget_report.limited_samples,
                           "worst_speed_ratio": round(part.retarget_report.worst_speed_ratio, 4),
                           "verdict": part.verdict.as_dict()}}
    if link_figures is not None:
        result["link"] = link_figures
    server = part.session.get("server")
    if server is not None and server.recording is not None:  # the simulator has stopped: its record is complete
        part.session["record_problem"] = save_record(record_path(args.record, rig, len(rig_paths(args))), server)
        if report is not None and link_figures is None and from_start:  # (on Link: the session's clock)
            result["simulated"] = analyse_recording(rig, trajectory, plan.beat_times, server.recording, report,
                                                    server.started_at)
        result["simulated"] = {**result.get("simulated", {}), "stalls": stall_summary(server)}
    if report is not None:
        _print_report(result)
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


def _print_report(result: dict) -> None:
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
    print_busy_machine(result["frames"], result["overruns"], sim.get("stalls"))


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


def _serial_ports(find: bool) -> int:
    from ..bus.serial_ports import find_new_port, serial_ports
    from .output import format_table

    if find:
        try:
            port = find_new_port(input)
        except LookupError as exc:
            raise MidiDancerError(str(exc)) from None
        except EOFError:
            raise MidiDancerError("--find needs a terminal to answer its prompts") from None
        print(f"the servos' adapter is {port}: use --port {port}, or set port = \"{port}\" in the rig's [bus]")
        return 0
    ports = serial_ports()
    if not ports:
        print("no serial ports")
        return 0
    print(format_table(("port", "description", "usb id", "kind"),
                       [(p.device, p.description, p.usb_id, p.kind) for p in ports]))
    return 0
