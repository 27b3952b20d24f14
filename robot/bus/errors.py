"""The driver's errors: each one line naming the port or the servo."""

from __future__ import annotations

from midi_dancer.errors import EXIT_NOT_READY, MidiDancerError


class BusError(MidiDancerError):
    """The bus or a servo failed in a way the user must know about (exit code 4 when nothing moved; a
    performance turns one into a safety stop, exit code 3)."""

    exit_code = EXIT_NOT_READY


class SafetyError(BusError):
    """A value outside a joint's calibrated limits was about to be written (nothing was sent)."""


class LinkLost(BusError):
    """The serial link to the servos failed while in use (the adapter unplugged, the simulator gone)."""
