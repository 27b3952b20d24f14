"""The `midi-dancer` console script. The ending signals are handled before the command's modules are
imported (about a second and a half): a Ctrl-C or SIGTERM then is one line and its exit code, never a
traceback or a silent death."""

from __future__ import annotations

import contextlib
import sys

from .stop_signals import exit_code, interrupt_on_signals


def main() -> int:
    interrupt_on_signals()
    try:
        from .cli import main as run_command
    except KeyboardInterrupt as interrupted:
        with contextlib.suppress(OSError, ValueError):
            print("midi-dancer: interrupted", file=sys.stderr)
        return exit_code(interrupted)
    return run_command()
