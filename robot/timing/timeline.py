"""When a song plays: the map between song time (s of the plan) and the monotonic clock, shared by
every rig of a show and by its music.

- `SharedStart`: several rigs in one process start the song together, once every one of them has
  ramped to its start pose (a rig's start ramp depends on where it stood); time runs as written.
- `LinkTimeline`: the song follows an Ableton Link session. Its first bar line lands on a bar line of
  the shared timeline (quantum = the song's bar, in quarter notes) — the next one once every rig is
  ready; when `wait_for_play`, the bar the session's transport starts on (start/stop sync: a DAW
  starts on a bar line, so its bar 1 is the song's; every robot sees it within a few ms and joins
  that bar, catching up its first frames) — and a quarter note
  of the song lasts a beat of the session: a tempo change of the session stretches the song's timing
  from that instant (the shapes are not re-planned). The session stopping its transport ends the show.

A timeline answers `song_time(t)` (None until the start is known; before the start song time
before it) and
`wall_time(song_s)` (None until then), from the session's state at the moment of asking, so a tempo
change is followed from the next frame on.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from midi_dancer.planner.music.song import Song
from midi_dancer.planner.music.timing import TempoMap

from .link import LinkSession, LinkState

START_LEAD_S = 0.15  # the song starts at least this long after the last rig is ready (the first frames' lead)
CATCH_UP_S = 0.15  # a transport seen playing this soon after a bar line started the song on that bar


class Timeline(Protocol):
    """Song time ↔ monotonic time, for the rigs and the music of one show."""

    def ready(self, now_s: float) -> None:
        """One rig is at its start pose (and holding it)."""

    def song_time(self, t_s: float) -> float | None:
        """Song seconds at monotonic time `t_s` (less than the start's before it; None until it is known)."""

    def wall_time(self, song_s: float) -> float | None:
        """Monotonic time of song time `song_s` (None until the start is known)."""

    def ended_by(self) -> str | None:
        """Why the show must end now though the song has not (the session stopped), or None."""


@dataclass(frozen=True)
class SongBeats:
    """A song's time in quarter notes (Link's beats): its tempo map, where its first bar starts, and the
    length of that bar (the Link quantum)."""

    tempo: TempoMap
    first_bar_quarter: float
    quantum: float
    bpm: float  # the song's opening tempo (quarter notes a minute)

    @classmethod
    def of(cls, song: Song, from_s: float = 0.0) -> SongBeats:
        """The song's beats, from its first bar line — or from the bar line at `from_s` (a start at a bar)."""
        tpq = song.ticks_per_quarter
        bar_ticks = song.grid.ticks[song.grid.bar_start]
        first_bar = float(bar_ticks[0]) if len(bar_ticks) else 0.0
        if from_s > 0:
            first_bar = float(song.tempo.ticks(from_s))
        signature = song.meter.signature_at(first_bar)
        quantum = signature.numerator * 4.0 / signature.denominator
        return cls(song.tempo, first_bar / tpq, quantum, float(song.tempo.bpm()[0]))

    def quarters_at(self, song_s: float) -> float:
        """Quarter notes from the song's start at song time `song_s` (before 0: at the opening tempo)."""
        if song_s < 0:
            return song_s * self.bpm / 60.0
        return float(self.tempo.ticks(song_s)) / self.tempo.ticks_per_quarter

    def seconds_at(self, quarters: float) -> float:
        """Song time at `quarters` quarter notes from the start (before 0: at the opening tempo)."""
        if quarters < 0:
            return quarters * 60.0 / self.bpm
        return float(self.tempo.seconds(quarters * self.tempo.ticks_per_quarter))


class SharedStart:
    """`rigs` rigs start the song (at song time `from_s`) together, START_LEAD_S after the last is ready;
    time runs as written."""

    def __init__(self, rigs: int, from_s: float = 0.0) -> None:
        self.rigs, self.from_s = rigs, from_s
        self._ready: list[float] = []
        self._start: float | None = None
        self._lock = threading.Lock()

    def ready(self, now_s: float) -> None:
        with self._lock:
            self._ready.append(now_s)
            if len(self._ready) == self.rigs:
                self._start = max(self._ready) + START_LEAD_S

    def song_time(self, t_s: float) -> float | None:
        return None if self._start is None else t_s - self._start + self.from_s

    def wall_time(self, song_s: float) -> float | None:
        return None if self._start is None else self._start + song_s - self.from_s

    def ended_by(self) -> str | None:
        return None


LINK_STOPPED = "stopped by the Link session (its transport stopped)"


class LinkTimeline:
    """The song on the Link session's timeline (module docstring). `start_beat` is the session beat of
    the song's first bar line, once chosen; `tempo_log` keeps (monotonic s, BPM) at each tempo seen."""

    def __init__(self, session: LinkSession, beats: SongBeats, rigs: int = 1, wait_for_play: bool = True,
                 announce: Callable[[str], None] = lambda text: None) -> None:
        self.session, self.beats, self.rigs, self.wait_for_play = session, beats, rigs, wait_for_play
        self.announce = announce  # a line for the user when every rig is ready, and when the song starts
        self.start_beat: float | None = None
        self.tempo_log: list[tuple[float, float]] = []
        self._ready = 0
        self._played = False
        self._stopped = False
        self._lock = threading.Lock()
        session.set_quantum(beats.quantum)

    def state(self) -> LinkState:
        """The session now; chooses the start bar when everything is ready and notes tempo changes."""
        state = self.session.state()
        with self._lock:
            if not self.tempo_log or abs(self.tempo_log[-1][1] - state.tempo_bpm) > 1e-3:
                self.tempo_log.append((state.at_s, state.tempo_bpm))
            if self.start_beat is None and self._ready >= self.rigs and (state.playing or not self.wait_for_play):
                self.start_beat = self._start_bar(state)
                self.announce(f"link: the song starts on beat {self.start_beat:g} of the session "
                              f"({state.tempo_bpm:.1f} BPM, {state.peers} peer(s))")
            if state.playing:
                self._played = True
            elif self._played and self.start_beat is not None and self.wait_for_play:
                self._stopped = True
        return state

    def _start_bar(self, state: LinkState) -> float:
        """The bar the transport started on when it is no older than CATCH_UP_S (the song then starts
        with the DAW's bar 1); else the next bar line at least START_LEAD_S away."""
        if self.wait_for_play:
            bar = (state.beat // state.quantum) * state.quantum
            if (state.beat - bar) * 60.0 / state.tempo_bpm <= CATCH_UP_S:
                return float(bar)
        return state.next_bar(state.at_s + START_LEAD_S)

    def ready(self, now_s: float) -> None:
        with self._lock:
            self._ready += 1
            everyone = self._ready == self.rigs
        if everyone:
            self.announce("link: ready at the start pose, waiting for the session to play" if self.wait_for_play
                          else "link: ready at the start pose, starting on the next bar line")

    def song_time(self, t_s: float) -> float | None:
        state = self.state()
        if self.start_beat is None:
            return None
        return self.beats.seconds_at(state.beat_at(t_s) - self.start_beat + self.beats.first_bar_quarter)

    def wall_time(self, song_s: float) -> float | None:
        state = self.state()
        if self.start_beat is None:
            return None
        return state.time_of_beat(self.start_beat + self.beats.quarters_at(song_s) - self.beats.first_bar_quarter)

    def ended_by(self) -> str | None:
        return LINK_STOPPED if self._stopped else None

    def describe(self) -> dict:
        """For the report: the start beat, the tempi seen (BPM) and the peers."""
        state = self.session.state()
        return {"start_beat": self.start_beat, "quantum": self.beats.quantum, "peers": state.peers,
                "tempo_bpm": [round(bpm, 3) for _, bpm in self.tempo_log],
                "tempo_changes_at_s": [round(t, 4) for t, _ in self.tempo_log]}


class TimelineClock:
    """A clock on a timeline, for the music (MidiPlayer): `wait_until(song_s)` returns `lead_s` before
    the song time's monotonic time, recomputed as it nears (a tempo change moves it)."""

    RECHECK_S = 0.01  # the wall time of a deadline is recomputed at least this often

    def __init__(self, timeline: Timeline, lead_s: float = 0.0, now: Callable[[], float] = time.monotonic) -> None:
        self.timeline, self.lead_s, self.now = timeline, lead_s, now

    def wait_until(self, song_s: float) -> float:
        """Sleep until `lead_s` before song time `song_s`; returns how late we woke (s, ≥ 0)."""
        while True:
            wall = self.timeline.wall_time(song_s)
            remaining = self.RECHECK_S if wall is None else wall - self.lead_s - self.now()
            if remaining <= 0:
                break
            time.sleep(min(remaining, self.RECHECK_S))
        return -remaining

    def elapsed(self) -> float:
        t = self.timeline.song_time(self.now() + self.lead_s)
        return 0.0 if t is None else t
