"""The `midi-dancer` command (robot/cli/command.py: its subcommands, one line per failure, the exit
codes of docs/index.md). This package's own module is light: the console script handles the signals
that end a process before the command's modules are imported (about a second and a half), so a Ctrl-C
or SIGTERM then is one line and its exit code, never a traceback or a silent death."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Sequence

from ..stop_signals import exit_code, interrupt_on_signals


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command (`argv`: its arguments, default sys.argv); returns the exit code."""
    from .command import main as run_command

    return run_command(argv)


def console() -> int:
    """The `midi-dancer` console script (and `python -m midi_dancer.robot.cli`)."""
    try:  # a signal while the handlers go in (each raises at once) is one line too
        interrupt_on_signals()
        if sys.argv[1:] == ["--version"]:  # answered before the command's modules are imported (~1 s)
            from midi_dancer import __version__

            print(f"midi-dancer {__version__}")
            return 0
        from . import command
    except KeyboardInterrupt as interrupted:
        with contextlib.suppress(OSError, ValueError):
            print("midi-dancer: interrupted", file=sys.stderr)
        return exit_code(interrupted)
    return command.main()
