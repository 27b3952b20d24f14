"""Stage control over OSC (QLab and other show-control desks speak it): the address space of
docs/show.md, checked before anything happens.

Every message is `/midi-dancer/<command>` with its arguments; with a shared-secret token, the token is
the first argument of every message. A packet that does not parse, an unknown address, a wrong token,
or arguments of the wrong number or type get an error reply (and a line in the log) and change nothing.
Replies go to the sender's address and port: `/midi-dancer/reply <command> ok|error <text>`, and
`/midi-dancer/status <json>` for status.

`StageControl.handle(datagram)` does the checking and calls the `Stage` (the show itself: the CLI's
`midi-dancer stage`); a `Stage` method raising MidiDancerError is an error reply with its line.
"""

from __future__ import annotations

import hmac
import json
import socket
from collections.abc import Callable
from typing import Protocol

from midi_dancer.planner.errors import MidiDancerError
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_packet import OscPacket, ParseError

PREFIX = "/midi-dancer/"
REPLY_ADDRESS = PREFIX + "reply"
STATUS_ADDRESS = PREFIX + "status"
MAX_DATAGRAM = 65_536
MAX_TEXT = 4096  # a path or a style name longer than this is not one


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
                 log: Callable[[str], None] = lambda line: None) -> None:
        self.stage, self.token, self.log = stage, token, log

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
        if self.token is not None:
            given = params[0] if params and isinstance(params[0], str) else ""
            if not hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode()):
                return self._error(command, "wrong or missing token")
            params = params[1:]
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
        self.log(f"osc: {command}: {text}")
        return REPLY_ADDRESS, [command, "ok", text]

    def _error(self, command: str, text: str) -> tuple[str, list]:
        self.log(f"osc: error: {command}: {text}")
        return REPLY_ADDRESS, [command, "error", text]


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
