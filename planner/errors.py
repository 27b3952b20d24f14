"""The planner's own error: a song it cannot use (its base and the exit codes: midi_dancer/errors.py)."""

from __future__ import annotations

from os import PathLike

from midi_dancer.errors import MidiDancerError


class SongError(MidiDancerError):
    """A MIDI song that cannot be used: names the file and the problem."""

    def __init__(self, source: str | PathLike[str] | None, problem: str) -> None:
        self.source = str(source) if source is not None else None
        self.problem = problem
        where = f"{self.source}: " if self.source else ""
        super().__init__(f"{where}{problem}")
