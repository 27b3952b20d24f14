"""The desk's state machine: the show a show-control desk drives over OSC (robot/show/desk_osc.py
`Stage`: load, style, start at a bar, stop, status) — a loaded song planned for every rig, one
performance at a time on a thread of its own. Between songs no show runs: the robots are at rest with
torque off. A song is loaded (read, planned, retargeted: seconds to minutes) on a thread of its own, so
the desk's cues are answered meanwhile; a `stop` or another `load` cancels it."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

import mido
from midi_dancer.errors import EXIT_SAFETY_STOP, MidiDancerError
from midi_dancer.planner.inputs import printable
from midi_dancer.planner.music import Song
from midi_dancer.planner.music.song import read_midi, song_from_midi

from ..deadlines import DeadlineClock
from ..midi.player import MidiPlayer
from ..midi.schedule import midi_schedule, schedule_from
from ..rig import Rig
from ..safety import StopRequest
from .parts import Part, prepare_part
from .request import ShowRequest, named_style
from .run import run_show, song_timeline

DESK_STOPPED = "stopped by the desk (/midi-dancer/stop)"


class Loading:
    """A song being loaded on a thread of its own: its outcome (a line), or why it failed."""

    def __init__(self, song: str, style: str, load: Callable[[Loading], None]) -> None:
        """`load(self)` does the work on `thread` (not started yet)."""
        self.song, self.style, self._load = song, style, load
        self.cancelled = self.reported = False
        self.outcome: str | None = None
        self.failure: str | None = None
        self.thread = threading.Thread(name="stage-load", daemon=True, target=self._run)

    def _run(self) -> None:
        try:
            self._load(self)
        except MidiDancerError as exc:
            self.failure = f"cannot load {self.song}: {exc}"
        except Exception as exc:  # noqa: BLE001 - a failed load is a line, never the end of the stage
            self.failure = f"cannot load {self.song}: {type(exc).__name__}: {exc}"


class StageShow:
    """The show the desk drives (robot/show/desk_osc.py `Stage`): a loaded song planned for every rig, one
    performance at a time on a thread of its own."""

    def __init__(self, request: ShowRequest, rigs: list[Rig], music_port, link, style_name: str = "default",
                 log: Callable[[str], None] = lambda line: print(line, file=sys.stderr)) -> None:
        """`music_port`: where the song's music goes (a mido-like output, or None); `link`: the Link session
        (or None); `log` gets each line the desk has to say (a load's outcome, a failure, a verdict)."""
        self.request, self.rigs, self.music_port, self.link, self.log = request, rigs, music_port, link, log
        self.style_name = style_name
        self.midi: mido.MidiFile | None = None
        self.song = None
        self.parts: list[Part] = []
        self.stop_request = StopRequest()
        self.thread: threading.Thread | None = None
        self._loading: Loading | None = None
        self._lock = threading.Lock()
        self.bar = 0
        self.last: list[dict] = []
        self.failure: MidiDancerError | None = None

    @property
    def performing(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def _idle(self, what: str) -> None:
        if self.performing:
            raise MidiDancerError(f"cannot {what} while a song is performing: stop first")

    def load(self, song: str) -> str:
        """Read, plan and retarget `song` on a thread of its own (a song loading before is cancelled); its
        outcome goes to the log (`report_loading`) and to `status`."""
        self._idle("load a song")
        with self._lock:
            if self._loading is not None:
                self._loading.cancelled = True  # superseded: its result is dropped when it comes
            self._loading = Loading(song, self.style_name, self._load_now)
        self._loading.thread.start()
        return f"loading {song} (planning: `status` says when it is ready)"

    def _load_now(self, job: Loading) -> None:
        warnings: list[str] = []
        midi = read_midi(job.song, warnings)
        loaded = song_from_midi(midi, job.song, warnings)
        for text in loaded.warnings:
            self.log(f"midi-dancer: warning: {printable(f'{loaded.source}: {text}')}")
        parts = self._prepare(loaded, job.style)
        with self._lock:
            if job is self._loading and not job.cancelled:
                self.midi, self.song, self.parts = midi, loaded, parts
                job.outcome = f"loaded {job.song}: {loaded.duration_s:.1f} s, {self.bars} bars"

    def report_loading(self) -> None:
        """A load that has ended: its line in the log (once)."""
        job = self._loading
        if job is not None and not job.thread.is_alive() and not job.reported:
            job.reported = True
            if not job.cancelled:
                self.log(f"stage: {job.outcome or job.failure}")

    @property
    def loading(self) -> bool:
        return self._loading is not None and self._loading.thread.is_alive() and not self._loading.cancelled

    def style(self, name: str) -> str:
        self._idle("change the style")
        if self.loading:
            raise MidiDancerError("a song is loading: change the style after it has loaded")
        if self.song is not None:
            self.parts = self._prepare(self.song, name)
        else:
            named_style(name)  # a bad name is an error now, not at the next load
        self.style_name = name
        return f"style {name}"

    def _prepare(self, song: Song, style_name: str) -> list[Part]:
        style = named_style(style_name)
        parts = [prepare_part(song, rig, style, self.request, shared=True, style_name=style_name)  # (a timeline)
                 for rig in self.rigs]
        for note in (note for part in parts for note in part.notes):
            self.log(note)
        return parts

    @property
    def bars(self) -> int:
        return int(len(self.song.grid.bar_seconds)) if self.song is not None else 0

    def start(self, bar: int) -> str:
        self._idle("start")
        if self.loading:
            raise MidiDancerError(f"{self._loading.song} is still loading: start when `status` says ready")
        if self.song is None:
            raise MidiDancerError("no song loaded: /midi-dancer/load PATH first")
        if not 1 <= bar <= self.bars:
            raise MidiDancerError(f"bar {bar}: the song has bars 1–{self.bars}")
        from_s = float(self.song.grid.bar_seconds[bar - 1]) if bar > 1 else 0.0
        self.stop_request = StopRequest()
        timeline = song_timeline(self.song, len(self.parts), self.request, self.link, from_s, shared=True,
                                 announce=self.log)
        music = None
        if self.music_port is not None:
            music = MidiPlayer(self.music_port, schedule_from(midi_schedule(self.midi), from_s), DeadlineClock(0.0))
        self.bar = bar
        self.thread = threading.Thread(target=self._perform, args=(music, timeline, from_s), name="stage-show",
                                       daemon=True)
        self.thread.start()
        return f"starting {self.song.source} at bar {bar}"

    def _perform(self, music, timeline, from_s: float) -> None:
        result = run_show(self.parts, self.request, self.stop_request, music, timeline, from_s)
        self.last = result.rigs
        if result.failure is not None:
            self.log(f"stage: {result.failure}")
            if result.failure.exit_code == EXIT_SAFETY_STOP:  # a safety stop ends the stage: look at the robot
                self.failure = result.failure

    def stop(self) -> str:
        if self.loading:
            self._loading.cancelled = True
            return f"loading {self._loading.song} cancelled"
        if not self.performing:
            return "nothing is performing"
        self.stop_request.ask(DESK_STOPPED)
        return "stopping: ramping to rest"

    def interrupt(self) -> None:
        """Ctrl-C: stop the song the safe way (a second one: torque off where the robots are)."""
        if self.performing:
            self.stop_request.request()

    def wait(self) -> None:
        while self.performing:
            self.thread.join(timeout=0.1)

    def status(self) -> dict:
        job = self._loading
        return {"state": "performing" if self.performing else "loading" if self.loading else "idle",
                "loading": None if job is None or job.cancelled else {
                    "song": job.song, "done": not job.thread.is_alive(), "outcome": job.outcome or job.failure},
                "song": self.song.source if self.song is not None else None, "bars": self.bars,
                "style": self.style_name, "rigs": [rig.name for rig in self.rigs],
                "started_at_bar": self.bar if self.bar else None, "link": self.link is not None,
                "last": [{"rig": r["rig"], "ended": r["ended"], "exit_code": r["exit_code"]} for r in self.last]}
