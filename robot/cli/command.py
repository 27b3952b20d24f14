"""The `midi-dancer` command: subcommands, one line per failure, and the exit codes of docs/index.md
(0 done, 1 a bug, 2 bad input, 3 a safety stop, 4 not ready — nothing moved, 128 + N ended by signal N:
130 Ctrl-C, 143 SIGTERM, 129 SIGHUP, 131 SIGQUIT).

Each command group lives in its own module with a `register(subparsers)` function (which module
registers which command: robot/cli/commands.py); a command's handler takes the parsed arguments and
returns the exit code. Only the command's own module is imported.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Sequence
from importlib import import_module

from midi_dancer.errors import EXIT_OK, EXIT_USER_ERROR, MidiDancerError
from midi_dancer.planner.inputs import printable

from ..stop_signals import exit_code
from .commands import COMMANDS, DESCRIPTION, command_modules, command_parser, summary_parser


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of `command` alone (only its module imported), or of every command."""
    modules = [COMMANDS[command][0]] if command in COMMANDS else command_modules()
    return command_parser([import_module(f"{__package__}.{name}") for name in modules], description=DESCRIPTION)


def parser_for(argv: Sequence[str]) -> argparse.ArgumentParser:
    """The parser `argv` needs: its command's (`midi-dancer COMMAND …`), else one that only lists the
    commands (`--help`, `--version`, no command or a wrong one) and imports none of them."""
    return build_parser(argv[0]) if argv and argv[0] in COMMANDS else summary_parser()


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; a user error prints one line on stderr and returns 2."""
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        args = parser_for(argv).parse_args(argv)
    except SystemExit as done:  # --help, or a wrong argument (its one line is printed)
        return done.code if isinstance(done.code, int) else EXIT_USER_ERROR
    try:
        return int(args.handler(args) or EXIT_OK)
    except MidiDancerError as error:
        print(f"midi-dancer: error: {printable(str(error))}", file=sys.stderr)
        return getattr(error, "exit_code", EXIT_USER_ERROR)
    except KeyboardInterrupt as interrupted:  # Ctrl-C, or another ending signal (robot/stop_signals.py)
        with contextlib.suppress(OSError, ValueError):
            print(f"midi-dancer: {str(interrupted) or 'interrupted'}", file=sys.stderr)
        return exit_code(interrupted)
    except BrokenPipeError:  # e.g. `midi-dancer melody song.mid | head`
        _detach_stdout()
        return EXIT_OK
    except OSError as error:  # a full disk, a vanished folder, `> /dev/full`: the machine's, not a bug
        where = f"{error.filename}: " if error.filename else "input/output failed: "
        print(f"midi-dancer: error: {printable(where + str(error.strerror or error))}", file=sys.stderr)
        _detach_stdout()
        return EXIT_USER_ERROR


def _detach_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit does not fail a second time
    (the Python docs' advice for SIGPIPE)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())

