"""`midi-dancer live`: dance to a keyboard player or a DAW in real time (or to a file played in)."""

from __future__ import annotations

import argparse
import sys

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.music.live_notes import Split
from midi_dancer.planner.music.pitch import note_number
from midi_dancer.planner.music.song import MAX_SONG_SECONDS, read_midi
from midi_dancer.planner.music.timing import MAX_BPM, MIN_BPM

from ..live.beats import LinkBeats
from ..live.engine import LiveEngine, LiveOptions
from ..live.runner import LiveReport, run_live
from ..midi.inbox import DelayedThru, Inbox, PortInbox, ScriptedInbox
from ..midi.ports import MidiPortError, input_names, open_output
from ..midi.schedule import schedule_with_clock
from ..midi.synth import open_synth
from ..perform.analysis import motion_record
from ..rig import load_rig
from ..rig.feedforward import compensation_advice
from ..rig.retarget import style_for_rig
from ..safety import INPUT_GONE, SafetyOptions
from ..show.ensemble import attempt
from ..show.session import (
    bus_session,
    finish_show,
    outcome,
    print_busy_machine,
    save_record,
    stall_summary,
    stop_on_signals,
)
from .bus_options import add_bus_options, check_sim_options
from .commands import summary
from .common import add_style_option, number, style_from_args, warn_skipped
from .show_options import add_link_options, link_session


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("live", help=summary("live"))
    add_bus_options(parser, sim_help="dry run on the simulated bus", quiet_help="no status line")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--midi-in", metavar="NAME", help="MIDI input port (`midi-dancer ports`)")
    source.add_argument("--from-file", metavar="SONG", nargs="?", const="",
                        help="rehearse: play a MIDI file into the live engine in real time (no file: the demo song)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lookahead", type=float, choices=(0.0,), metavar="0",
                      help="react now: each note is reached --reaction ms after it arrives (the default)")
    mode.add_argument("--delay", type=number(0, 10_000, "ms"), metavar="MS",
                      help="delay everything (motion and --midi-thru music) by MS: the planner sees MS ahead")
    parser.add_argument("--reaction", type=number(0, 10_000, "ms"), default=150.0, metavar="MS",
                        help="react mode: how long the wrist takes to reach each new note (default 150)")
    thru = parser.add_mutually_exclusive_group()
    thru.add_argument("--midi-thru", metavar="NAME", help="forward the input to this output (a synth), delayed")
    thru.add_argument("--sound", action="store_true",
                      help="play the input on the built-in synth (FluidSynth on the sound card), delayed as "
                           "--midi-thru; with --from-file: hear the song being rehearsed")
    parser.add_argument("--sound-driver", metavar="NAME", help="with --sound: the audio driver (alsa, jack, …)")
    parser.add_argument("--soundfont", metavar="FILE.sf2", help="with --sound: the SoundFont (default: the system's)")
    parser.add_argument("--bpm", type=number(MIN_BPM, MAX_BPM, "bpm"),
                        help="tempo when no MIDI clock comes (default: from the onsets)")
    split = parser.add_mutually_exclusive_group()
    split.add_argument("--split", default="C4", metavar="NOTE", help="notes at or above are melody (default C4)")
    split.add_argument("--melody-channels", metavar="1,2", help="melody channels (1–16); the others are rhythm")
    parser.add_argument("--idle", type=number(0.1, 3600, "s"), default=4.0, metavar="S",
                        help="silence this long: back to rest")
    parser.add_argument("--duration", type=number(0.1, MAX_SONG_SECONDS, "s"), metavar="S", help="stop after S seconds")
    add_style_option(parser)
    add_link_options(parser, song=False)
    parser.set_defaults(handler=run_live_command)


def _split(args: argparse.Namespace) -> Split:
    if args.melody_channels:
        try:
            channels = tuple(int(c) - 1 for c in args.melody_channels.split(","))
        except ValueError:
            raise MidiDancerError(f"--melody-channels {args.melody_channels!r}: give channel numbers 1–16") from None
        if not all(0 <= c <= 15 for c in channels):
            raise MidiDancerError(f"--melody-channels {args.melody_channels!r}: channels are 1–16")
        return Split(melody_channels=channels)
    try:
        return Split(split_key=note_number(args.split))
    except ValueError as exc:
        raise MidiDancerError(f"--split {args.split!r}: {exc}") from None


def _options(args: argparse.Namespace) -> LiveOptions:
    if args.delay is not None and not 0 < args.delay <= 10_000:
        raise MidiDancerError(f"--delay {args.delay:g}: give 1–10000 ms")
    if not 1 <= args.reaction <= 2000:
        raise MidiDancerError(f"--reaction {args.reaction:g}: give 1–2000 ms")
    if args.bpm is not None and not 20 <= args.bpm <= 400:
        raise MidiDancerError(f"--bpm {args.bpm:g}: give 20–400")
    return LiveOptions(delay_s=(args.delay or 0.0) / 1000.0, reaction_s=args.reaction / 1000.0, bpm=args.bpm,
                       idle_s=args.idle)


def _inbox(args: argparse.Namespace) -> Inbox:
    if args.midi_in is None and args.from_file is None:
        raise MidiDancerError("give --midi-in NAME (see `midi-dancer ports`) or --from-file SONG")
    if args.from_file is not None:
        warnings: list[str] = []
        midi = demo_midi() if args.from_file == "" else read_midi(args.from_file, warnings)
        warn_skipped(args.from_file, warnings)
        return ScriptedInbox(schedule_with_clock(midi))
    try:
        names = input_names()
    except Exception as exc:  # rtmidi.SystemError without ALSA/JACK
        raise MidiDancerError(f"no MIDI system available ({exc})") from None
    if args.midi_in not in names:
        raise MidiPortError(f"no MIDI input named {args.midi_in!r} (inputs: {', '.join(names) or 'none'})")
    return PortInbox(args.midi_in)


def run_live_command(args: argparse.Namespace) -> int:
    check_sim_options(args)
    if (args.sound_driver or args.soundfont) and not args.sound:
        raise MidiDancerError("--sound-driver and --soundfont need --sound")
    rig = load_rig(args.rig)
    options = _options(args)
    engine = LiveEngine(rig, style_for_rig(style_from_args(args), rig), options, _split(args))
    inbox = _inbox(args)  # the input first: without it there is no show
    port = None
    if args.sound:  # the synth's own latency comes off the delay: heard with the motion (in delay mode)
        port = open_synth(args.soundfont, args.sound_driver)
        print(f"sound: {port.describe()}", file=sys.stderr)
        inbox.thru = DelayedThru(port, max(0.0, options.delay_s - port.latency_s))
    elif args.midi_thru:
        port = open_output(args.midi_thru)
        inbox.thru = DelayedThru(port, options.delay_s) if port is not None else None
    mode = f"delay {options.delay_s * 1000:g} ms" if options.delay_s else f"react, reaction {options.lag_s * 1000:g} ms"
    advice = compensation_advice(rig, not args.no_latency, ideal_servos=args.sim and not args.physics)
    if advice:
        print(f"{rig.name}: {advice}", file=sys.stderr)
    session: dict = {}

    def show() -> LiveReport:
        with stop_on_signals() as stop, bus_session(rig, args.port, args.sim, args.faults, record=bool(args.record),
                                                    physics=args.physics, variant=args.variant) as (bus, server):
            session["server"] = server
            where = server.path + " (simulated)" if server else bus.port.getPortName()
            source = args.midi_in or (args.from_file or "the demo song") + " (played in)"
            print(f"live: {source} → {rig.name} on {where}, {mode}, {rig.control_hz:g} Hz; Ctrl-C stops",
                  file=sys.stderr)
            status = None if args.quiet or not sys.stderr.isatty() else _status_printer()  # (no `\r` in a log)
            try:
                return run_live(bus, engine, inbox, SafetyOptions(hold=args.hold),
                                latency_compensation=not args.no_latency, stop=stop, duration_s=args.duration,
                                status=status)
            finally:
                if status is not None:
                    print(file=sys.stderr)

    try:
        with link_session(args) as link:
            if link is not None:  # the session's beat, before MIDI clock and the onsets
                engine.planner.beats.link = LinkBeats(link)
            report, failure = attempt(show)
    finally:
        inbox.close()
        if args.sound:
            port.close()
    if report is not None and failure is None and report.ended == INPUT_GONE:
        failure = MidiDancerError("the MIDI input disappeared; the robot went back to rest and stopped")
    server = session.get("server")
    record_problem = save_record(args.record, server)
    result = {"rig": rig.name, "mode": mode, **outcome(report, failure)}
    if server is not None:
        result["sim_stalls"], result["sim_realtime"] = stall_summary(server), server.realtime
    if report is not None:
        print(_summary(report, result))
        result["motion"] = motion_record(rig, None, report.performance, np.zeros(0))  # for `midi-dancer report`
        print_busy_machine(result, result.get("sim_stalls"))
    return finish_show(args.report, result, failure, [record_problem])


def _summary(report: LiveReport, result: dict) -> str:
    reflect = (f", note → motion p50 {result['reflect_p50_ms']:.1f} ms p99 {result['reflect_p99_ms']:.1f} ms"
               if result["reflect_p50_ms"] is not None else "")
    return (f"live on {result['rig']}: {report.ended}, {result['frames']} frames, {report.notes} notes "
            f"({report.melody_notes} melody), {report.replans} replans{reflect}, overruns {result['overruns']}, "
            f"comm errors {result['comm_errors']}")


def _status_printer():
    state = {"last": -1.0}

    def show(t: float, engine: LiveEngine, report: LiveReport) -> None:
        if t - state["last"] < 0.5:
            return
        state["last"] = t
        beat_map = engine.planner.beats.beat_map()
        tempo = f"{beat_map.bpm:5.1f} bpm ({beat_map.source})" if beat_map else "tempo ?"
        beat = f"beat {int(beat_map.beat_at(t)) + 1}" if beat_map else ""
        sounding = len(engine.planner.notes.sounding())
        state_text = "resting" if engine.idle else "dancing"
        print(f"\r{t:7.1f} s  {tempo} {beat:>9}  notes {engine.stats.notes:5d} "
              f"sounding {sounding:2d}  {state_text}  bus errors {report.performance.comm_errors}  ",
              end="", file=sys.stderr, flush=True)

    return show
