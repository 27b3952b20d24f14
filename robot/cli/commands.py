"""Every `midi-dancer` command: the module of robot/cli that registers it and its one line of help, in
the order `midi-dancer --help` lists them; and the top-level parser. Light on purpose (argparse and the
package's version only): `--help` lists the commands without importing them, and a command imports only
its own module (robot/cli/command.py)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from midi_dancer import __version__
from midi_dancer.planner.inputs import printable

COMMANDS: dict[str, tuple[str, str]] = {  # name: (its module in robot/cli, its line in --help)
    "demo": ("demo", "run the main job on the bundled song with default settings"),
    "perform": ("perform", "perform a song on the robot (or, with --sim, on the simulated bus)"),
    "ports": ("perform", "list MIDI output and input ports (--serial: the serial ports)"),
    "report": ("report", "draw a performance report (perform --report R.json): planned vs true motion of each "
                         "joint, beats, comm errors"),
    "live": ("live", "dance live to a MIDI input (keyboard, DAW) with its clock"),
    "link": ("link", "show the Ableton Link session (peers, tempo, beat); set its tempo or start/stop its "
                     "transport"),
    "stage": ("stage", "wait for a show-control desk's cues over OSC: load, style, start at a bar, stop, status "
                       "(docs/show.md)"),
    "cue": ("cue", "send one signed cue to a `midi-dancer stage` (load, style, start, stop, status) and print "
                   "its reply"),
    "tracks": ("music", "the song's tracks with their role scores and the automatic choice"),
    "melody": ("music", "the melody note list: pitch, rhythm, intensity, isBeat, rests"),
    "demo-song": ("music", "write the bundled demo song (Bach, Air) as a MIDI file"),
    "segment": ("segment", "cut the melody into segments by the paper's objective"),
    "plan": ("motion", "plan the motion of a song: keys, beats, sway; summary or --json"),
    "plot": ("motion", "draw the wrist paths and the channels of a song's plan (PNG)"),
    "style": ("style", "list the style parameters, or print a style as TOML (--dump)"),
    "animate": ("character", "the performance as a character: BVH (Blender, MotionBuilder…) and a preview"),
    "retarget": ("retarget", "the plan as the rig's joint trajectory (CSV or NPZ) + feasibility"),
    "rig": ("rig", "the rig as a physical model (rig export --mjcf|--urdf)"),
    "sim": ("sim", "simulated servos of a rig on a pseudo-terminal (prints its path)"),
    "scan": ("bringup", "find every servo on a port: ID, model, firmware, baud, state"),
    "check": ("bringup", "everything a performance relies on, with a verdict"),
    "calibrate": ("bringup", "hand-guided zero, direction and limits; or --latency"),
    "setup": ("bringup", "give one servo its ID and baud rate (asks before each EEPROM write)"),
}
DESCRIPTION = "Make a Dynamixel robot (or a character) perform music from MIDI."


def summary(command: str) -> str:
    """The command's one line in `midi-dancer --help`."""
    return COMMANDS[command][1]


def command_modules() -> list[str]:
    """The modules of robot/cli that register commands, each once, in the order of COMMANDS."""
    return list(dict.fromkeys(module for module, _ in COMMANDS.values()))


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a wrong argument is one line (the usage stays in --help), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {printable(message)} (see {self.prog} --help)\n")


def command_parser(groups: Sequence[Any], **kwargs: Any) -> OneLineParser:
    """The `midi-dancer COMMAND …` parser for these command groups (modules with `register(subparsers)`)."""
    parser, sub = _top_parser(**kwargs)
    for group in groups:
        group.register(sub)
    return parser


def summary_parser() -> OneLineParser:
    """A parser that knows every command by name and line only: for `--help`, no command, or a wrong one."""
    parser, sub = _top_parser(description=DESCRIPTION)
    for name in COMMANDS:
        sub.add_parser(name, help=summary(name))
    return parser


def _top_parser(**kwargs: Any) -> tuple[OneLineParser, argparse._SubParsersAction]:
    parser = OneLineParser(prog="midi-dancer", **kwargs)
    parser.add_argument("--version", action="version", version=f"midi-dancer {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    return parser, sub
