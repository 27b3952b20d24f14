"""`midi-dancer perform` (the main job) and `midi-dancer ports`."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from midi_dancer.errors import MidiDancerError

from ..deadlines import DeadlineClock
from ..midi.player import MidiPlayer
from ..midi.ports import input_names, output_names
from ..midi.schedule import midi_schedule
from ..rig import COMPENSATIONS, STREAMING, Rig, load_rig
from ..show.parts import Part, prepare_part
from ..show.request import ShowRequest, check_rigs
from ..show.run import run_show, song_timeline
from ..show.session import finish_show, stop_on_signals
from .bus_options import add_bus_options, check_sim_options
from .commands import summary
from .common import add_song_command, midi_from_args, named_style, rig_paths
from .progress import ProgressLine
from .show_options import add_link_options, check_show_options, link_session, show_request
from .sound import add_audio_options, add_music_options, check_audio_options, open_music, write_audio


def register(sub: argparse._SubParsersAction) -> None:
    parser = add_song_command(sub, "perform", run_perform, style=True, json=False, several_styles=True)
    add_bus_options(parser, sim_help="dry run: start the simulated bus and perform on it",
                    quiet_help="no progress line", several_rigs=True)
    parser.add_argument("--stream", choices=STREAMING, help="streaming (default: the rig file's)")
    parser.add_argument("--compensation", choices=COMPENSATIONS,
                        help="how goals make up for the servos' tracking: lag (measured lags) or model (the rig's "
                             "physics; docs/performing.md) (default: the rig file's)")
    add_music_options(parser)
    add_audio_options(parser, soundfont=False)
    add_link_options(parser)

    ports = sub.add_parser("ports", help=summary("ports"))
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
    check_rigs(rigs, args.sim)
    styles = _styles(args, len(rigs))
    midi, song = midi_from_args(args)
    write_audio(args, midi)  # before the show: the sound file of what the robot is about to dance
    shared = len(rigs) > 1 or args.link  # on a timeline: several rigs started together, or Link's
    request = show_request(args, len(rigs), melody_track=args.melody_track, rhythm_track=args.rhythm_track,
                           stream=args.stream)
    port = open_music(args)  # (a sound driver asked for that cannot start is an error before the planning)
    try:
        parts = prepare_parts(song, rigs, styles, request, shared)
        music = MidiPlayer(port, midi_schedule(midi), DeadlineClock(0.0)) if port is not None else None
        with link_session(args, song) as link, stop_on_signals() as stop:
            timeline = song_timeline(song, len(rigs), request, link, shared=shared,
                                     announce=lambda text: print(text, file=sys.stderr))
            result = run_show(parts, request, stop, music, timeline)
    finally:
        if port is not None:
            port.close()
    return finish_show(args.report, result.as_dict(), result.failure, [part.record_problem for part in parts])


def prepare_parts(song, rigs: list[Rig], styles: list[tuple[str, object]], request: ShowRequest,
                  shared: bool) -> list[Part]:
    """Each rig's part, with a progress line while it is retargeted and its notes (the verdict) on stderr."""
    parts = []
    for rig, (name, style) in zip(rigs, styles, strict=True):
        with ProgressLine(f"retargeting for {rig.name}") as progress:
            parts.append(prepare_part(song, rig, style, request, shared, name, progress))
        for note in parts[-1].notes:
            print(note, file=sys.stderr)
    return parts


def _rig(path: str, args: argparse.Namespace) -> Rig:
    rig = load_rig(path)
    return dataclasses.replace(rig, compensation=args.compensation) if args.compensation else rig


def _styles(args: argparse.Namespace, rigs: int) -> list[tuple[str, object]]:
    """(name, style) for each rig."""
    names = args.style or ["default"]
    if len(names) not in (1, rigs):
        raise MidiDancerError(f"give --style once, or once per --rig ({rigs} rigs, {len(names)} styles)")
    return [(name, named_style(name)) for name in (names * rigs if len(names) == 1 else names)]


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
