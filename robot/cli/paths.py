"""Output paths: exactly the path given, never one of the command's inputs, checked before the work."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from midi_dancer.errors import MidiDancerError


def check_output(path: str | None, suffixes: tuple[str, ...], inputs: tuple[str | None, ...] = ()) -> None:
    """Refuse (one line) an output path whose extension is not one of `suffixes`, that is one of the
    command's `inputs` (it would destroy it), or whose folder is missing or not writable."""
    if not path:
        return
    out = Path(path)
    for source in inputs:
        if source and _same_file(out, Path(source)):
            raise MidiDancerError(f"{path}: is an input of this command; choose another output file")
    if out.suffix.lower() not in suffixes:
        raise MidiDancerError(f"{path}: the output must end in {' or '.join(suffixes)} (nothing was written)")
    folder = out.resolve().parent
    if not folder.is_dir():
        raise MidiDancerError(f"{path}: cannot write (no folder {folder})")
    if not os.access(folder, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise MidiDancerError(f"{path}: cannot write (permission denied)")


def _same_file(a: Path, b: Path) -> bool:
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


# the arguments that name files a command reads (`--rig` and `--style` may be given several times)
INPUT_OPTIONS = ("song", "rig", "style", "from_file", "faults", "report_file", "trajectory", "soundfont", "melody")


def command_inputs(args: argparse.Namespace) -> tuple[str | None, ...]:
    """The files a command reads, by its arguments (those it has; every value of a repeatable one)."""
    values: list[str] = []
    for name in INPUT_OPTIONS:
        value = getattr(args, name, None)
        values += [v for v in (value if isinstance(value, list) else [value]) if isinstance(v, str)]
    if getattr(args, "reads_record", False) and isinstance(args.record, str):
        values.append(args.record)  # (`rig render --record` reads a record; perform's --record writes one)
    return tuple(values)


def checked_output(args: argparse.Namespace, path: str | None, suffixes: tuple[str, ...]) -> str | None:
    """`path` after `check_output` against the command's own inputs."""
    check_output(path, suffixes, command_inputs(args))
    return path
