"""Stage control over OSC (QLab and other show-control desks speak it): the address space of
docs/show.md, checked before anything happens.

Every message is `/midi-dancer/<command>` with its arguments; with a shared-secret token, the first
argument of every message authenticates it (robot/show/cues.py: signed, or the bare token on
loopback). A packet that does not parse, an unknown address, a failed authentication, or arguments of
the wrong number or type get an error reply (and a line in the log, at most `LOG_BURST` of them every
`LOG_WINDOW_S`: a flood of junk does not fill the disk) and change nothing.
Replies go to the sender's address and port: `/midi-dancer/reply <command> ok|error <text>`, and
`/midi-dancer/status <json>` for status.

`StageControl.handle(datagram)` does the checking and calls the `Stage` (the show itself: the CLI's
`midi-dancer stage`); whatever a `Stage` method raises — MidiDancerError, an OSError ("File name too
long"), a bug — is an error reply with its line: no cue ends the stage.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Callable
from typing import Protocol

from midi_dancer.errors import MidiDancerError
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_packet import OscPacket, ParseError

from .cues import CueRefused, CueVerifier

PREFIX = "/midi-dancer/"
REPLY_ADDRESS = PREFIX + "reply"
STATUS_ADDRESS = PREFIX + "status"
MAX_DATAGRAM = 65_536
MAX_TEXT = 4096  # a path or a style name longer than this is not one
LOG_BURST = 20  # error lines logged at most in each LOG_WINDOW_S (then one line counting the rest)
LOG_WINDOW_S = 10.0


class Stage(Protocol):
    """What the desk can ask of the show; each returns a line for the reply (or raises MidiDancerError)."""

    def load(self, song: str) -> str: ...

    def style(self, name: str) -> str: ...

    def start(self, bar: int) -> str: ...

    def stop(self) -> str: ...

    def status(self) -> dict: ...


# command → (the types of its arguments after the token, how many of them may be left out from the end)
COMMANDS: dict[str, tuple[tuple[type, ...], int]] = {
    "load": ((str,), 0),  # a MIDI file's path, on the stage machine
    "style": ((str,), 0),  # a style preset or a style file
    "start": ((int,), 1),  # the bar to start at (1, the default: the song's start)
    "stop": ((), 0),
    "status": ((), 0),
}


class StageControl:
    """Checks each datagram and calls the stage; returns the replies to send (address, arguments)."""

    def __init__(self, stage: Stage, token: str | None = None,
                 log: Callable[[str], None] = lambda line: None, plain_token: bool = True,
                 now: Callable[[], float] = time.monotonic) -> None:
        """`plain_token`: a bare token authenticates a cue (a stage on loopback); else cues are signed."""
        self.stage, self.log, self.now = stage, log, now
        self.verifier = CueVerifier(token, plain_token) if token is not None else None
        self._window_start, self._errors_in_window, self._unlogged = now(), 0, 0

    def handle(self, datagram: bytes) -> list[tuple[str, list]]:
        try:
            messages = list(OscPacket(datagram).messages)
        except (ParseError, ValueError, IndexError, TypeError, OverflowError) as exc:
            return [self._error("?", f"not an OSC packet ({type(exc).__name__})")]
        if not messages:  # a bundle whose contents do not parse
            return [self._error("?", "no OSC message in the packet")]
        replies = []
        for timed in messages:
            message = timed.message
            address = getattr(message, "address", "")
            command = address[len(PREFIX):] if address.startswith(PREFIX) else None
            replies.append(self._one(command, address, list(getattr(message, "params", []))))
        return replies

    def _one(self, command: str | None, address: str, params: list) -> tuple[str, list]:
        if command not in COMMANDS:
            return self._error(str(address)[:80] or "?", f"unknown address {str(address)[:80]!r} (docs/show.md)")
        if self.verifier is not None:
            try:
                params = self.verifier.verify(address, params)
            except CueRefused as refused:
                return self._error(command, str(refused))
            except Exception as exc:  # noqa: BLE001 - arguments nobody expected: refused, never a crash
                return self._error(command, f"cannot check this cue ({type(exc).__name__})")
        kinds, optional = COMMANDS[command]
        if not len(kinds) - optional <= len(params) <= len(kinds):
            return self._error(command, f"takes {len(kinds)} argument(s), got {len(params)}")
        for value, kind in zip(params, kinds, strict=False):
            if not isinstance(value, kind) or isinstance(value, bool) or (isinstance(value, str) and
                                                                           not 0 < len(value) <= MAX_TEXT):
                return self._error(command, f"argument {value!r:.40} is not a {kind.__name__}")
        try:
            if command == "status":
                return STATUS_ADDRESS, [json.dumps(self.stage.status())]
            if command == "start":
                text = self.stage.start(params[0] if params else 1)
            elif command == "stop":
                text = self.stage.stop()
            else:
                text = getattr(self.stage, command)(params[0])
        except MidiDancerError as exc:
            return self._error(command, str(exc))
        except OSError as exc:  # e.g. a style "file" name too long for the file system
            return self._error(command, f"{str(exc.filename or '')[:80]}: {exc.strerror or exc}")
        except Exception as exc:  # noqa: BLE001 - a bug in one cue must not end the show's stage
            return self._error(command, f"internal error ({type(exc).__name__}: {str(exc)[:200]})")
        self.log(f"osc: {command}: {text}")
        return REPLY_ADDRESS, [command, "ok", text[:MAX_TEXT]]

    def _error(self, command: str, text: str) -> tuple[str, list]:
        self._log_error(f"osc: error: {command}: {text[:300]}")
        return REPLY_ADDRESS, [command, "error", text[:MAX_TEXT]]

    def _log_error(self, line: str) -> None:
        """At most LOG_BURST error lines a window; the ones left out are counted in the next window's first."""
        now = self.now()
        if now - self._window_start >= LOG_WINDOW_S:
            if self._unlogged:
                self.log(f"osc: {self._unlogged} more error(s) in {now - self._window_start:.0f} s not logged "
                         "(a flood of bad packets?)")
            self._window_start, self._errors_in_window, self._unlogged = now, 0, 0
        if self._errors_in_window < LOG_BURST:
            self._errors_in_window += 1
            self.log(line)
        else:
            self._unlogged += 1


def encode(address: str, args: list) -> bytes:
    """An OSC message as a datagram."""
    builder = OscMessageBuilder(address=address)
    for arg in args:
        builder.add_arg(arg)
    return builder.build().dgram


def open_socket(host: str, port: int) -> socket.socket:
    """The control port: UDP on `host`:`port` (127.0.0.1 unless opened to the network on purpose)."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise MidiDancerError(f"OSC: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
    return sock


def serve_once(sock: socket.socket, control: StageControl, timeout_s: float) -> bool:
    """Take one datagram (waiting up to `timeout_s`), handle it and send its replies; False when none came."""
    sock.settimeout(timeout_s)
    try:
        datagram, sender = sock.recvfrom(MAX_DATAGRAM)
    except TimeoutError:
        return False
    for address, args in control.handle(datagram):
        try:
            sock.sendto(encode(address, args), sender)
        except OSError as exc:  # the sender is gone: its reply with it
            control.log(f"osc: cannot reply to {sender[0]}:{sender[1]} ({exc.strerror or exc})")
    return True
