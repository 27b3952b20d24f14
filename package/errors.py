"""The base of every error a user can cause, and every exit code of the command — for planner/ and
robot/ alike (the planner's own, SongError, is in planner/errors.py).

The CLI prints ``str(error)`` on one line and exits with the error's `exit_code`; programming errors stay
tracebacks (exit 1). The exit codes (docs/index.md, "Exit codes") are stated here and nowhere else; a
process ended by signal N exits 128 + N (robot/stop_signals.py).
"""

from __future__ import annotations

EXIT_OK = 0  # done
EXIT_BUG = 1  # a bug: a traceback
EXIT_USER_ERROR = 2  # bad input: a file, an argument, an output that cannot be written
EXIT_SAFETY_STOP = 3  # a show stopped for safety (the robot went to rest, or torque off)
EXIT_NOT_READY = 4  # the bus, the robot or the stage is not ready: nothing moved


class MidiDancerError(Exception):
    """Base class of every error a user can cause (bad file, bad argument, missing port...)."""

    exit_code = EXIT_USER_ERROR
