"""Signed cues: what proves a cue came from the desk, and only once (docs/show.md, "Authentication").

A plain token travels in clear in every packet: anyone on the stage network who sees one cue can send
their own, or send the same one again. A signed cue's first argument is instead

    v1:<counter>:<hex HMAC-SHA256 of the token over the canonical cue>

where the counter is the sender's clock in microseconds since the Unix epoch and the canonical cue is
the JSON text `["v1",<counter>,"<address>",[<the arguments after this one>]]` (no spaces, ASCII; a
blob as its hex digits). The
stage refuses a signature that does not match (compared in constant time), a counter more than
`MAX_SKEW_S` from its own clock (a recording replayed later) and a counter not above the last one it
accepted (a packet replayed at once). Its clock and the desk's must agree within `MAX_SKEW_S` (NTP).
Plain-token cues are taken only by a stage that listens on this machine alone (loopback).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import time
from collections.abc import Callable, Sequence

VERSION = "v1"
MAX_SKEW_S = 30.0  # a cue whose counter is further than this from the stage's clock is refused


class CueRefused(ValueError):
    """A cue whose authentication failed: its one-line reason."""


def canonical(counter: int, address: str, args: Sequence[object]) -> bytes:
    """What is signed: the version, the counter, the address and the arguments, as compact JSON."""
    return json.dumps([VERSION, counter, address, list(args)], separators=(",", ":"), ensure_ascii=True,
                      default=_other).encode()


def _other(value: object) -> str:
    """An OSC argument JSON has no type for: a blob as its hex digits, anything else as its repr."""
    return value.hex() if isinstance(value, bytes) else repr(value)


def signature(token: str, counter: int, address: str, args: Sequence[object]) -> str:
    return hmac.new(token.encode(), canonical(counter, address, args), hashlib.sha256).hexdigest()


def sign(token: str, address: str, args: Sequence[object], now: Callable[[], float] = time.time) -> list:
    """The arguments of a signed cue: the authentication first, then `args`."""
    counter = int(now() * 1_000_000)
    return [f"{VERSION}:{counter}:{signature(token, counter, address, args)}", *args]


class CueVerifier:
    """Checks each cue's authentication against `token`; `plain`: a bare token is accepted too (loopback)."""

    def __init__(self, token: str, plain: bool, now: Callable[[], float] = time.time) -> None:
        self.token, self.plain, self.now = token, plain, now
        self.last_counter = 0

    def verify(self, address: str, params: list) -> list:
        """The cue's arguments after its authentication; raises CueRefused (saying why) when it fails."""
        given = params[0] if params and isinstance(params[0], str) else ""
        if given.startswith(VERSION + ":"):
            self._signed(given, address, params[1:])
        elif not self.plain:
            raise CueRefused("this stage is on the network: cues must be signed (`midi-dancer cue`, docs/show.md)")
        elif not hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode()):
            raise CueRefused("wrong or missing token")
        return params[1:]

    def _signed(self, given: str, address: str, args: list) -> None:
        _, counter_text, mac = (given.split(":", 2) + ["", ""])[:3]
        try:
            counter = int(counter_text)
        except ValueError:
            raise CueRefused("a signed cue's counter is not a number") from None
        if not hmac.compare_digest(mac.encode("ascii", "replace"),
                                   signature(self.token, counter, address, args).encode()):
            raise CueRefused("wrong signature (another token, or the cue was changed)")
        if abs(counter / 1_000_000 - self.now()) > MAX_SKEW_S:
            raise CueRefused(f"a stale cue (its clock is more than {MAX_SKEW_S:g} s from the stage's: replayed, or "
                             "the two clocks disagree)")
        if counter <= self.last_counter:
            raise CueRefused("a replayed cue (its counter is not above the last one taken)")
        self.last_counter = counter
