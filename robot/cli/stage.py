"""`midi-dancer stage`: the robots wait for cues from a show-control desk over OSC (docs/show.md) — load
a song, choose a style, start at a bar, stop (ramp to rest), report status — and perform each song as
`perform` does (one or several rigs, the built-in synth or a MIDI output, `--link` for a DAW's beat).

Between songs no show runs: the robots are at rest with torque off. A song is loaded (read, planned,
retargeted: seconds to minutes) on a thread of its own, so the desk's cues and Ctrl-C are answered
meanwhile; a `stop` or another `load` cancels it. Ctrl-C (or SIGTERM, SIGHUP, SIGQUIT) stops a song the
safe way and ends the command; a second one during the ramp to rest turns torque off where the robots
are.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace

import mido
from midi_dancer.planner.errors import MidiDancerError
from midi_dancer.planner.music.song import read_midi, song_from_midi

from ..deadlines import DeadlineClock
from ..midi.player import MidiPlayer
from ..midi.schedule import midi_schedule, schedule_from
from ..safety import StopRequest
from ..stage.control import StageControl, open_socket, serve_once
from ..stage.ensemble import first_failure, run_together
from ..stage.timeline import LinkTimeline, SharedStart, SongBeats
from .common import add_style_option, named_style, number, warn_skipped
from .perform import Part, part_result, part_show, prepare_part
from .retarget import rig_paths
from .session import add_bus_options, check_sim_options, stop_on_signals
from .show_options import add_link_options, check_rig_ports, link_session
from .sound import add_music_options, check_music_options, open_music

DEFAULT_OSC_PORT = 9000
TOKEN_ENVIRONMENT = "MIDI_DANCER_OSC_TOKEN"
DESK_STOPPED = "stopped by the desk (/midi-dancer/stop)"
POLL_S = 0.2  # the control port is looked at this often for a stop request meanwhile


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("stage", help="wait for a show-control desk's cues over OSC: load, style, start at a "
                                          "bar, stop, status (docs/show.md)")
    parser.add_argument("song", nargs="?", metavar="SONG", help="a song to load now (default: none until /load)")
    add_bus_options(parser, sim_help="dry run: every song on the simulated bus", quiet_help="no progress line",
                    several_rigs=True, outputs=False)  # each song's summary goes to the log, how it ended to
    # /midi-dancer/status
    add_style_option(parser)
    add_music_options(parser)
    add_link_options(parser)
    parser.add_argument("--osc-host", default="127.0.0.1", metavar="ADDRESS",
                        help="listen on this address (default 127.0.0.1: this machine only; 0.0.0.0 opens it to "
                             "the network — give a token then)")
    parser.add_argument("--osc-port", type=int, default=DEFAULT_OSC_PORT, metavar="PORT",
                        help=f"UDP port (default {DEFAULT_OSC_PORT})")
    parser.add_argument("--osc-token", metavar="SECRET",
                        help="the desk's shared secret: cues signed with it (`midi-dancer cue`), or on loopback "
                             f"starting with it (default: ${TOKEN_ENVIRONMENT}, if set)")
    parser.add_argument("--for", dest="duration", type=number(0.1, 86_400 * 7, "s"), metavar="S",
                        help="end after S seconds (default: until Ctrl-C)")
    parser.set_defaults(handler=run_stage)


def run_stage(args: argparse.Namespace) -> int:
    check_sim_options(args)
    check_music_options(args)
    if not 1 <= args.osc_port <= 65535:
        raise MidiDancerError(f"--osc-port {args.osc_port}: give 1–65535")
    token = args.osc_token or os.environ.get(TOKEN_ENVIRONMENT) or None
    loopback = is_loopback(args.osc_host)
    if not loopback and token is None:
        raise MidiDancerError(f"--osc-host {args.osc_host} is open to the network: give a token (--osc-token or "
                              f"${TOKEN_ENVIRONMENT}), or anyone on it can start the robots")
    from ..rig import load_rig

    rigs = [load_rig(path) for path in rig_paths(args)]
    check_rig_ports(rigs, args)
    sock = open_socket(args.osc_host, args.osc_port)
    port = open_music(args, hear_it="`--midi-out NAME` for a synth")
    try:
        with link_session(args) as link, stop_on_signals() as ended:
            stage = StageShow(args, rigs, port, link)
            if args.song:
                print(f"stage: {stage.load(args.song)}", file=sys.stderr)
            control = StageControl(stage, token, log=lambda line: print(line, file=sys.stderr), plain_token=loopback)
            print(f"stage: listening for OSC on {args.osc_host}:{args.osc_port}"
                  + ((" (token required)" if loopback else " (signed cues only)") if token else "")
                  + "; Ctrl-C ends", file=sys.stderr)
            until = None if args.duration is None else time.monotonic() + args.duration
            seen = 0
            while until is None or time.monotonic() < until:
                if ended.count > seen:  # each Ctrl-C also goes to the show (the second: torque off now)
                    seen = ended.count
                    stage.interrupt()
                    if not stage.performing:
                        break
                if (ended.is_set() or stage.failure is not None) and not stage.performing:
                    break
                serve_once(sock, control, POLL_S)
                stage.report_loading()
            stage.interrupt()
            stage.wait()
    finally:
        sock.close()
        if port is not None:
            port.close()
    failure = stage.failure
    if failure is not None:
        raise failure
    return 0


def is_loopback(host: str) -> bool:
    """Whether `host` is this machine only (a name that resolves to loopback addresses only, too)."""
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except (OSError, UnicodeError):
        return False
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)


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
    """The show the desk drives (robot/stage/control.py `Stage`): a loaded song planned for every rig, one
    performance at a time on a thread of its own."""

    def __init__(self, args: argparse.Namespace, rigs: list, music_port, link) -> None:
        self.args, self.rigs, self.music_port, self.link = args, rigs, music_port, link
        self.style_name = args.style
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
        self._options = SimpleNamespace(**{**vars(args), "rig": rig_paths(args), "stream": None,
                                           "melody_track": None, "rhythm_track": None})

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
        warn_skipped(loaded.source, loaded.warnings)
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
                print(f"stage: {job.outcome or job.failure}", file=sys.stderr)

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

    def _prepare(self, song, style_name: str) -> list[Part]:
        style = named_style(style_name)
        return [prepare_part(song, rig, style, self._options, shared=True, style_name=style_name)  # (a timeline)
                for rig in self.rigs]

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
        timeline = (LinkTimeline(self.link, SongBeats.of(self.song, from_s), len(self.parts),
                                 self.args.link_start == "play", announce=lambda text: print(text, file=sys.stderr))
                    if self.link is not None else SharedStart(len(self.parts), from_s))
        music = None
        if self.music_port is not None:
            music = MidiPlayer(self.music_port, schedule_from(midi_schedule(self.midi), from_s), DeadlineClock(0.0))
        shows = [part_show(part, self._options, self.stop_request, music if i == 0 else None, timeline,
                           first=i == 0, from_s=from_s) for i, part in enumerate(self.parts)]
        self.bar = bar
        self.thread = threading.Thread(target=self._perform, args=(shows, timeline), name="stage-show", daemon=True)
        self.thread.start()
        return f"starting {self.song.source} at bar {bar}"

    def _perform(self, shows, timeline) -> None:
        outcomes = run_together(shows, self.stop_request, [rig.name for rig in self.rigs])
        link_figures = timeline.describe() if isinstance(timeline, LinkTimeline) else None
        self.last = [part_result(self.song, part, report, failure, self._options, link_figures, self.bar == 1)
                     for part, (report, failure) in zip(self.parts, outcomes, strict=True)]
        failure = first_failure(outcomes)
        if failure is not None:
            print(f"stage: {failure}", file=sys.stderr)
            if getattr(failure, "exit_code", 0) == 3:  # a safety stop ends the stage: look at the robot first
                self.failure = failure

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
