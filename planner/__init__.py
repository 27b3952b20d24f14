"""Music → motion: pure computation (no serial port, no MIDI port, no clock)."""
