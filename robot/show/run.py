"""A show run: every rig's part on its own bus — one rig alone, several side by side on one timeline, or
on an Ableton Link session — and how it ended, as one result (its JSON report keeps one shape whoever
asked for it: `perform`, the desk)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.music import Song

from ..midi.player import MidiPlayer
from ..timing.link import LinkSession
from ..timing.timeline import LinkTimeline, SharedStart, SongBeats, Timeline
from .ensemble import attempt, first_failure, run_together
from .parts import Part, part_result, part_show
from .request import ShowRequest


@dataclass
class ShowResult:
    """Each rig's report (`rigs`, in the parts' order) and the failure the show exits with (None: it
    ended well)."""

    source: str
    rigs: list[dict]
    failure: MidiDancerError | None

    def as_dict(self) -> dict:
        """The JSON report: one rig's own, or for several their reports under `rigs`."""
        if len(self.rigs) == 1:
            return self.rigs[0]
        return {"source": self.source, "exit_code": getattr(self.failure, "exit_code", 0),
                "ended": self.rigs[0]["ended"] if self.failure is None else str(self.failure), "rigs": self.rigs}


def song_timeline(song: Song, rigs: int, request: ShowRequest, link: LinkSession | None, from_s: float = 0.0,
                  shared: bool = False, announce: Callable[[str], None] | None = None) -> Timeline | None:
    """The timeline a show runs on: the Link session's (with `link`), else one start for every rig (several
    rigs, or `shared`), else none (the machine's own clock); the song from song time `from_s`."""
    if link is not None:
        return LinkTimeline(link, SongBeats.of(song, from_s), rigs, request.link_start_on_play, announce=announce)
    return SharedStart(rigs, from_s) if rigs > 1 or shared else None


def run_show(parts: list[Part], request: ShowRequest, stop, music: MidiPlayer | None = None,
             timeline: Timeline | None = None, from_s: float = 0.0) -> ShowResult:
    """Perform every part (the music beside the first), on `timeline` from song time `from_s`, until each
    has ended; a rig that stops stops the others the safe way."""
    shows = [part_show(part, request, stop, music if i == 0 else None, timeline, first=i == 0, from_s=from_s)
             for i, part in enumerate(parts)]
    names = [part.rig.name for part in parts]
    outcomes = run_together(shows, stop, names) if len(shows) > 1 else [attempt(shows[0])]
    link_figures = timeline.describe() if isinstance(timeline, LinkTimeline) else None
    results = [part_result(part.song, part, report, failure, request, link_figures, from_s == 0.0)
               for part, (report, failure) in zip(parts, outcomes, strict=True)]
    return ShowResult(parts[0].song.source, results, first_failure(outcomes))
