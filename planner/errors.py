"""The project's own exception types for errors a user can cause.

The CLI prints ``str(error)`` on one line and exits non-zero; programming errors stay tracebacks.
"""

from __future__ import annotations

from os import PathLike


class MidiDancerError(Exception):
    """Base class of every error a user can cause (bad file, bad argument, missing port...)."""


class SongError(MidiDancerError):
    """A MIDI song that cannot be used: names the file and the problem."""

    def __init__(self, source: str | PathLike[str] | None, problem: str) -> None:
        self.source = str(source) if source is not None else None
        self.problem = problem
        where = f"{self.source}: " if self.source else ""
        super().__init__(f"{where}{problem}")
